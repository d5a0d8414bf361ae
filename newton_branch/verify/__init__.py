"""The gates: whether a solver's result counts, one module per application (docs/design.md, "The
matched-accuracy gate"), used alike by the tests, the scenes, ``regress``, the tuner and the benchmarks.

* ``ik``: quality of IK solutions and the matched-accuracy verdict against native;
* ``trajectory``: final costs against native and the linear-solve gate against a float64 block Thomas;
* ``contact``: a substep's responses, rows, impulses and joint velocities against native's.

Pure numpy: solvers are read through their attributes; nothing here imports Warp, Newton or ``apps/``.
"""
