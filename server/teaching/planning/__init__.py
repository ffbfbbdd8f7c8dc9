"""Compiled planning kernels (numba) used by the planning teachers.

``pomcp_kernels`` holds the POMCP search over the thesis learner and the
transcript particle filter that updates its belief (thesis 3.4, appendix B.3).
The modules here are pure functions over arrays; the teachers in
``server.teaching.teachers`` own the configuration, the state and the seeds.
"""
