"""Compiled planning kernels (numba) used by the planning teachers.

``pomcp_kernels`` holds the thesis learner as the planners simulate it and the POMCP search over it (thesis
3.4, appendix B.3); ``belief_kernels`` the transcript particle filter that updates a planner's belief;
``lookahead_kernels`` the one-step lookahead with common random numbers that ``pomcp-robust`` plans with.
The modules here are pure functions over arrays; the teachers in ``server.teaching.teachers`` own the
configuration, the state and the seeds.
"""
