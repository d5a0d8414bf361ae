"""Lowering a plan under a schedule to Warp: the tables, the kernels and the generated modules.

* ``tables``: the plan's host-built tables and the workspace layout (nothing re-decides the plan);
* ``fronts``, ``lanes``, ``coefficients``: the table-driven kernels shared by every plan;
* ``classops``, ``tileops``: per-class operators as cached function factories with literal sizes;
* ``specialized``, ``blocks``, ``linearize``: the generated modules (plan-unrolled front code,
  BLOCK tile kernels, residual linearization), written through ``writer`` with their provenance.
"""
