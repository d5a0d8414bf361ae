"""The problem (paper Sec. III-A): blocks of unknowns, exact relations, typed residual and quadratic terms.

* ``articulation``: topology of a rooted forest of bodies (pure Python);
* ``blocksets``: tangents, twists, free blocks, their slices and structure snapshots (pure Python);
* ``termspec``: what the planner needs of a term (pure Python);
* ``samples``, ``terms``: sample types, kinematic helpers and ``@br.residual`` / ``br.quadratic`` / ``br.damping``;
* ``problem``: ``br.Problem``, which validates every binding; ``dofrows``: ``br.DofRows``.

Nothing is imported here, so the planner reads the pure-Python modules without importing Warp.
"""
