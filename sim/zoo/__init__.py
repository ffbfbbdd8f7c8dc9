"""The student zoo (issue 12 §1): families of simulated students that depart from the teachers' model.

``families``: the learners and the named, parameterised families (``FAMILIES``);
``run``: one student taught by one teacher through the Engine, and the whole zoo
over a process pool; ``cli``: ``teachd bench zoo``. See docs/zoo.md.
"""
