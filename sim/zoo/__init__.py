"""The student zoo (issue 12 §1): families of simulated students that depart from the teachers' model.

``families``: the learners and the named, parameterised families (``FAMILIES``);
``run``: one student taught by one teacher through the Engine, and the whole zoo
over a process pool; ``clients``: the asynchronous clients a student can be
taught behind (latency, batched posts, offline sessions, decisions pending), and
``client_bench`` their runs beside their baselines; ``cli``: ``teachd bench
zoo`` (``--clients``). See docs/zoo.md.
"""
