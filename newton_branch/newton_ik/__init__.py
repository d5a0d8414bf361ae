"""Newton's IK plumbing, below the IK adapter and the trajectory baseline that both build on it.

* ``_newton``: every Newton name they rely on, private ones included, imported in one place;
* ``model``: dof coordinates, locked joints, ``joint_dof_mask`` checks, the reduced articulation;
* ``objective``: ``BranchObjective`` (an objective as a ``@br.residual``: the one path of every objective),
  ``Links``, ``Dofs``; ``objectives``: ``IKObjectivePosture``, Newton's objectives as ``BranchObjective``s,
  ``validate_objectives``, ``make_objectives``; ``residuals``: Newton's objectives as ``@br.residual`` terms.

It knows Newton and the core, nothing above: ``adapters/`` and ``baselines/`` import it, never the reverse.
The public names stay where users find them, ``newton_branch.adapters.ik``.
"""
