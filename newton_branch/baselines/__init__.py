"""Baselines: the solvers newton-branch is measured against that are not Newton's own classes.

* ``trajectory``: ``TrajectoryIKDense``, Levenberg-Marquardt over whole trajectories in Newton's style with
  a hand-written block-Thomas Cholesky (the registry's ``trajectory:native``, and the class whose linear
  solve ``adapters.trajectory.TrajectoryIKBranch`` replaces), its kernels and the trajectory objectives.

The external baselines of the benchmarks (pytorch_kinematics, PyRoki) stay in ``bench/``: they need
packages the library does not depend on.
"""
