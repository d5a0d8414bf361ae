<?xml version="1.0" encoding="utf-8"?><testsuites name="pytest tests"><testsuite name="pytest" errors="0" failures="21" skipped="2" tests="260" time="390.750" timestamp="2026-12-21T21:49:55.374805+00:00" hostname="vm"><testcase classname="tests.test_contact" name="test_free_running_substeps_stay_close_to_native" time="5.189"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">@pytest.mark.slow
    def test_free_running_substeps_stay_close_to_native():
        """Free-running (each solver from its own last state) on the smoke scene, five substeps: what the
        paper's gate asks of a whole run; the standing ANYmal is chaotic enough to part by 1e-4 (see
        ``gate.lockstep``)."""
        scene = _scene("smoke")
        runs = []
        for cls, options in ((STEEL, {}), (SolverSteelBranch, {"order": "dense", "schedule": "levels"})):
            solver = _solver(cls, scene, **options)
            (s0, s1), control, pipeline, contacts = scene.substep_buffers()
            steps = []
            for _ in range(SUBSTEPS):
                pipeline.collide(s0, contacts)
                solver.step(s0, s1, control, contacts, DT)
                s0, s1 = s1, s0
&gt;               steps.append(gate.substep_arrays(solver, s0))
                             ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:113: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fbe07025910&gt;
state = &lt;newton._src.sim.state.State object at 0x7fbe04659e50&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_articulation" name="test_loop_closing_joint_is_rejected" time="2.594" /><testcase classname="tests.test_articulation" name="test_articulation_validation" time="0.001" /><testcase classname="tests.test_cuda_host_paths" name="test_schedule_reports_and_tile_budget_with_cuda_block_sizes" time="2.569"><failure message="ValueError: robot file '/tmp/nb/newton_branch/assets/robots/unitree_g1/g1_29dof_rev_1_0.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'">cuda = cuda:0

    def test_schedule_reports_and_tile_budget_with_cuda_block_sizes(cuda):
        """Threads per block, threads per instance and shared memory as a CUDA launch runs them."""
&gt;       plan = ik_plans("g1", 4)[1]("tree")
               ^^^^^^^^^^^^^^^^^

tests/test_cuda_host_paths.py:143: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_cuda_host_paths.py:65: in ik_plans
    ik = ik_problem(robot(name), instances=rows)
                    ^^^^^^^^^^^
tests/conftest.py:121: in robot
    return loaded(name, floating).articulation
           ^^^^^^^^^^^^^^^^^^^^^^
tests/conftest.py:116: in loaded
    return load_robot(name, floating=floating, device=DEVICE)
           ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

robot = 'g1', floating = True, device = 'cuda', geometry = False, base = None

    def load_robot(robot: str | None = None, floating: bool | None = None, device: str = "cpu", geometry: bool = False,
                   base: str | os.PathLike | None = None) -&gt; LoadedRobot:
        """Load ``robot`` (a shipped name, a path or a Newton bundled asset) into a Newton model and an articulation.
    
        Args:
            robot: See ``resolve``.
            floating: Give the root a free joint where the file has none (URDF roots are fixed otherwise);
                ``None``: the shipped robot's default (``False`` for files).
            device: Warp device for the model.
            geometry: Load visual/collision geometry; not needed for planning or IK.
            base: Folder for relative paths.
    
        Raises:
            ValueError: For a missing, unreadable or malformed file (the parser's reason included).
            NotImplementedError: For a loop-closing joint.
        """
        import newton
    
        import newton_branch as br
    
        source = resolve(robot, base)
        path = source.path
        floating = source.floating if floating is None else bool(floating)
        text, mjcf = robot_xml(path, geometry)
        builder = newton.ModelBuilder()
        try:
            add = builder.add_mjcf if mjcf else builder.add_urdf
            add(path if geometry else text, floating=True if floating else None, collapse_fixed_joints=True)  # a path: meshes resolve beside it
            model = builder.finalize(device=device)
        except Exception as exc:  # noqa: BLE001 - importer errors come in many types
&gt;           raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
E           ValueError: robot file '/tmp/nb/newton_branch/assets/robots/unitree_g1/g1_29dof_rev_1_0.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'

../nb/newton_branch/adapters/robots.py:190: ValueError</failure></testcase><testcase classname="tests.test_articulation" name="test_paper_robot_tangent_sizes[anymal-18]" time="4.129" /><testcase classname="tests.test_cuda_host_paths" name="test_the_name_check_catches_a_missing_name" time="0.002" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[tree-levels-smoke]" time="5.521"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'smoke', order = 'tree', schedule = 'levels', specialize = False

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fd481bc2ea0&gt;
state = &lt;newton._src.sim.state.State object at 0x7fd478ba5ac0&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_contact" name="test_response_blocks_are_steels_exact_propagation_responses" time="5.562"><failure message="IndexError: list index out of range">def test_response_blocks_are_steels_exact_propagation_responses():
        """The tree plan's ``Solver.response_blocks`` of the inertia problem, moved from the articulation
        origin to each body's centre of mass (``T R T^T``, ``T = [[I, -[c]x], [0, I]]``, ``c`` Steel's
        ``_propagation_body_com_rel``), equal Steel's exact per-body responses ``(A M^-1 A^T)_bb`` of its
        propagation plan (``_propagation_body_response``) at the active bodies, on the same state (the
        groundwork of the tree plan under ``articulated_contact_response="propagation"``)."""
        scene = _scene("smoke")
        model = scene.model
        steel = STEEL(model, articulation_constraint_max=ROWS, articulated_contact_response="propagation", propagation_cached_response=False)
        ours = SolverSteelBranch(model, articulation_constraint_max=ROWS, order="tree", schedule="levels")
        for solver in (steel, ours):
            (s0, s1), control, pipeline, contacts = scene.substep_buffers()
            pipeline.collide(s0, contacts)
            solver.step(s0, s1, control, contacts, DT)
        exact = steel._propagation_body_response.numpy().astype(np.float64)
        com = steel._propagation_body_com_rel.numpy().astype(np.float64)
        counts, lists = steel._propagation_body_count.numpy(), steel._propagation_body_list.numpy()
&gt;       group = ours._branch_groups[ours.replaced[0]]
                                    ^^^^^^^^^^^^^^^^
E       IndexError: list index out of range

tests/test_contact.py:239: IndexError</failure></testcase><testcase classname="tests.test_cuda_host_paths" name="test_untuned_auto_on_cuda_picks_a_cuda_candidate" time="0.007" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[dense-levels-smoke]" time="5.531"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'smoke', order = 'dense', schedule = 'levels', specialize = False

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7f9251f3c590&gt;
state = &lt;newton._src.sim.state.State object at 0x7f9248634da0&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_cuda_host_paths" name="test_targets_on_another_device_than_the_model_are_refused" time="4.052" /><testcase classname="tests.test_coupling" name="test_block_tridiagonal_every_schedule[chrono]" time="4.654" /><testcase classname="tests.test_cuda_host_paths" name="test_ik_auto_on_cuda_leaves_out_what_is_too_slow_to_compile[ur10]" time="2.677"><failure message="ValueError: robot file '/tmp/nb/newton_branch/assets/robots/ur10/ur10.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'">cuda = cuda:0, name = 'ur10'
tmp_path = PosixPath('/tmp/pytest-of-root/pytest-1/popen-gw8/test_ik_auto_on_cuda_leaves_ou0')

    @pytest.mark.parametrize("name", ["ur10", "h1"])
    def test_ik_auto_on_cuda_leaves_out_what_is_too_slow_to_compile(cuda, name, tmp_path):
        """``IKOptimizerBranch``'s ``"auto"`` for ``cuda:0``: a CUDA candidate, never one ``slow_to_compile``
        leaves out there (the H1's plan-specialised serial module is predicted above the compile budget)."""
        from newton_branch.adapters import ik as ik_adapter
    
&gt;       ik, plan_of = ik_plans(name, 17)
                      ^^^^^^^^^^^^^^^^^^

tests/test_cuda_host_paths.py:105: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_cuda_host_paths.py:65: in ik_plans
    ik = ik_problem(robot(name), instances=rows)
                    ^^^^^^^^^^^
tests/conftest.py:121: in robot
    return loaded(name, floating).articulation
           ^^^^^^^^^^^^^^^^^^^^^^
tests/conftest.py:116: in loaded
    return load_robot(name, floating=floating, device=DEVICE)
           ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

robot = 'ur10', floating = False, device = 'cuda', geometry = False, base = None

    def load_robot(robot: str | None = None, floating: bool | None = None, device: str = "cpu", geometry: bool = False,
                   base: str | os.PathLike | None = None) -&gt; LoadedRobot:
        """Load ``robot`` (a shipped name, a path or a Newton bundled asset) into a Newton model and an articulation.
    
        Args:
            robot: See ``resolve``.
            floating: Give the root a free joint where the file has none (URDF roots are fixed otherwise);
                ``None``: the shipped robot's default (``False`` for files).
            device: Warp device for the model.
            geometry: Load visual/collision geometry; not needed for planning or IK.
            base: Folder for relative paths.
    
        Raises:
            ValueError: For a missing, unreadable or malformed file (the parser's reason included).
            NotImplementedError: For a loop-closing joint.
        """
        import newton
    
        import newton_branch as br
    
        source = resolve(robot, base)
        path = source.path
        floating = source.floating if floating is None else bool(floating)
        text, mjcf = robot_xml(path, geometry)
        builder = newton.ModelBuilder()
        try:
            add = builder.add_mjcf if mjcf else builder.add_urdf
            add(path if geometry else text, floating=True if floating else None, collapse_fixed_joints=True)  # a path: meshes resolve beside it
            model = builder.finalize(device=device)
        except Exception as exc:  # noqa: BLE001 - importer errors come in many types
&gt;           raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
E           ValueError: robot file '/tmp/nb/newton_branch/assets/robots/ur10/ur10.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'

../nb/newton_branch/adapters/robots.py:190: ValueError</failure></testcase><testcase classname="tests.test_coupling" name="test_C_is_read_by_reference" time="4.167" /><testcase classname="tests.test_articulation" name="test_malformed_robot_file[&lt;robot name='r'&gt;&lt;link name='a'&gt;&lt;/robot&gt;-not well-formed XML]" time="0.002" /><testcase classname="tests.test_articulation" name="test_malformed_robot_file[&lt;notarobot/&gt;-root element is &lt;robot&gt;]" time="0.002" /><testcase classname="tests.test_articulation" name="test_malformed_robot_file[&lt;robot name='r'&gt;&lt;joint name='j' type='revolute'&gt;&lt;parent link='nope'/&gt;&lt;child link='gone'/&gt;&lt;/joint&gt;&lt;/robot&gt;-could not be imported]" time="0.012" /><testcase classname="tests.test_articulation" name="test_missing_robot_file_and_unknown_name" time="0.024" /><testcase classname="tests.test_cuda_host_paths" name="test_solver_kernels_and_block_sizes_for_cuda" time="1.543"><failure message="ValueError: br.compile: the motion subspaces S of 'x' is on cuda:0, the solver on cpu">rng = Generator(PCG64) at 0x7F50291E58C0

    def test_solver_kernels_and_block_sizes_for_cuda(rng):
        """A solver compiled on the CPU names the modules CUDA would load (instance blocks: the barrier driver
        instead of the CPU's sequential one), at the block size CUDA launches them (``k`` x the widest level)."""
        from test_solver import build_problem
    
        prob, u, _, _ = build_problem(br.Articulation(parent=(-1, 0, 0, 1), dof_width=(1, 2, 1, 1)), 2, None, rng, [2, 3])
        plan = br.plan(prob, br.order.tree(u))
&gt;       solver = br.compile(plan, br.Schedule.instance_blocks(plan, k=2), device="cpu")
                 ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_cuda_host_paths.py:170: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
../nb/newton_branch/runtime/solver.py:86: in compile
    return Solver(plan, schedule, device, specialize=specialize, columns=int(columns), shared_memory_budget=shared_memory_budget,
../nb/newton_branch/runtime/solver.py:148: in __init__
    self.binding = Binding(self.problem, sym, plan, ws, self.work, dev, provenance)
                   ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/runtime/binding.py:99: in __init__
    self.S, self.X = self._factor_arrays()
                     ^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/runtime/binding.py:154: in _factor_arrays
    S = self.frames3(x.S, x.robot.n_dofs, wp.spatial_vector, f"the motion subspaces S of {x.name!r}")
        ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

self = &lt;newton_branch.runtime.binding.Binding object at 0x7f5029546f00&gt;
array = &lt;[AttributeError("'array' object has no attribute 'typecode'") raised in repr()] array object at 0x7f50295597c0&gt;
n = 5, dtype = &lt;class 'warp._src.types.spatial_vectorf'&gt;
what = "the motion subspaces S of 'x'"

    def frames3(self, array, n: int, dtype, what: str):
        """View a per-instance array ``(B, [T,] n)`` as ``(B, T, n)``."""
        T = (self.twists or self.tangents).n_frames
        if array is None:
            raise ValueError(f"br.compile: {what} is needed by the solver; pass it to br.tangents/br.twists")
        if not (hasattr(array, "ptr") and hasattr(array, "device")):
            array = wp.array(np.ascontiguousarray(array, dtype=np.float32), dtype=dtype, device=self.device)
        if array.dtype != dtype:
            raise TypeError(f"br.compile: {what} must be a wp.array of {wp.types.type_repr(dtype)}, got {wp.types.type_repr(array.dtype)}")
        if str(array.device) != str(self.device):
&gt;           raise ValueError(f"br.compile: {what} is on {array.device}, the solver on {self.device}")
E           ValueError: br.compile: the motion subspaces S of 'x' is on cuda:0, the solver on cpu

../nb/newton_branch/runtime/binding.py:144: ValueError</failure></testcase><testcase classname="tests.test_generated" name="test_generated_files_have_provenance_and_names[serial-True]" time="1.582" /><testcase classname="tests.test_cuda_host_paths" name="test_ik_auto_on_cuda_leaves_out_what_is_too_slow_to_compile[h1]" time="0.032"><failure message="ValueError: robot file '/tmp/nb/newton_branch/assets/robots/unitree_h1_with_hand/h1_with_hand.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'">cuda = cuda:0, name = 'h1'
tmp_path = PosixPath('/tmp/pytest-of-root/pytest-1/popen-gw8/test_ik_auto_on_cuda_leaves_ou1')

    @pytest.mark.parametrize("name", ["ur10", "h1"])
    def test_ik_auto_on_cuda_leaves_out_what_is_too_slow_to_compile(cuda, name, tmp_path):
        """``IKOptimizerBranch``'s ``"auto"`` for ``cuda:0``: a CUDA candidate, never one ``slow_to_compile``
        leaves out there (the H1's plan-specialised serial module is predicted above the compile budget)."""
        from newton_branch.adapters import ik as ik_adapter
    
&gt;       ik, plan_of = ik_plans(name, 17)
                      ^^^^^^^^^^^^^^^^^^

tests/test_cuda_host_paths.py:105: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_cuda_host_paths.py:65: in ik_plans
    ik = ik_problem(robot(name), instances=rows)
                    ^^^^^^^^^^^
tests/conftest.py:121: in robot
    return loaded(name, floating).articulation
           ^^^^^^^^^^^^^^^^^^^^^^
tests/conftest.py:116: in loaded
    return load_robot(name, floating=floating, device=DEVICE)
           ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

robot = 'h1', floating = True, device = 'cuda', geometry = False, base = None

    def load_robot(robot: str | None = None, floating: bool | None = None, device: str = "cpu", geometry: bool = False,
                   base: str | os.PathLike | None = None) -&gt; LoadedRobot:
        """Load ``robot`` (a shipped name, a path or a Newton bundled asset) into a Newton model and an articulation.
    
        Args:
            robot: See ``resolve``.
            floating: Give the root a free joint where the file has none (URDF roots are fixed otherwise);
                ``None``: the shipped robot's default (``False`` for files).
            device: Warp device for the model.
            geometry: Load visual/collision geometry; not needed for planning or IK.
            base: Folder for relative paths.
    
        Raises:
            ValueError: For a missing, unreadable or malformed file (the parser's reason included).
            NotImplementedError: For a loop-closing joint.
        """
        import newton
    
        import newton_branch as br
    
        source = resolve(robot, base)
        path = source.path
        floating = source.floating if floating is None else bool(floating)
        text, mjcf = robot_xml(path, geometry)
        builder = newton.ModelBuilder()
        try:
            add = builder.add_mjcf if mjcf else builder.add_urdf
            add(path if geometry else text, floating=True if floating else None, collapse_fixed_joints=True)  # a path: meshes resolve beside it
            model = builder.finalize(device=device)
        except Exception as exc:  # noqa: BLE001 - importer errors come in many types
&gt;           raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
E           ValueError: robot file '/tmp/nb/newton_branch/assets/robots/unitree_h1_with_hand/h1_with_hand.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'

../nb/newton_branch/adapters/robots.py:190: ValueError</failure></testcase><testcase classname="tests.test_cuda_host_paths" name="test_trajectory_auto_and_search_space_on_cuda" time="0.001" /><testcase classname="tests.test_cuda_host_paths" name="test_tuner_prunes_on_cuda" time="0.033"><failure message="ValueError: robot file '/tmp/nb/newton_branch/assets/robots/unitree_h1_with_hand/h1_with_hand.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'">cuda = cuda:0

    def test_tuner_prunes_on_cuda(cuda):
        from newton_branch.apps import tune
    
&gt;       ik, plan_of = ik_plans("h1", 17)
                      ^^^^^^^^^^^^^^^^^^

tests/test_cuda_host_paths.py:133: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_cuda_host_paths.py:65: in ik_plans
    ik = ik_problem(robot(name), instances=rows)
                    ^^^^^^^^^^^
tests/conftest.py:121: in robot
    return loaded(name, floating).articulation
           ^^^^^^^^^^^^^^^^^^^^^^
tests/conftest.py:116: in loaded
    return load_robot(name, floating=floating, device=DEVICE)
           ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

robot = 'h1', floating = True, device = 'cuda', geometry = False, base = None

    def load_robot(robot: str | None = None, floating: bool | None = None, device: str = "cpu", geometry: bool = False,
                   base: str | os.PathLike | None = None) -&gt; LoadedRobot:
        """Load ``robot`` (a shipped name, a path or a Newton bundled asset) into a Newton model and an articulation.
    
        Args:
            robot: See ``resolve``.
            floating: Give the root a free joint where the file has none (URDF roots are fixed otherwise);
                ``None``: the shipped robot's default (``False`` for files).
            device: Warp device for the model.
            geometry: Load visual/collision geometry; not needed for planning or IK.
            base: Folder for relative paths.
    
        Raises:
            ValueError: For a missing, unreadable or malformed file (the parser's reason included).
            NotImplementedError: For a loop-closing joint.
        """
        import newton
    
        import newton_branch as br
    
        source = resolve(robot, base)
        path = source.path
        floating = source.floating if floating is None else bool(floating)
        text, mjcf = robot_xml(path, geometry)
        builder = newton.ModelBuilder()
        try:
            add = builder.add_mjcf if mjcf else builder.add_urdf
            add(path if geometry else text, floating=True if floating else None, collapse_fixed_joints=True)  # a path: meshes resolve beside it
            model = builder.finalize(device=device)
        except Exception as exc:  # noqa: BLE001 - importer errors come in many types
&gt;           raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
E           ValueError: robot file '/tmp/nb/newton_branch/assets/robots/unitree_h1_with_hand/h1_with_hand.urdf' could not be imported by Newton: AttributeError: 'FakeCudaDevice' object has no attribute 'runtime'

../nb/newton_branch/adapters/robots.py:190: ValueError</failure></testcase><testcase classname="tests.test_generated" name="test_generated_files_import_and_compile_in_a_fresh_process[serial-True]" time="10.149" /><testcase classname="tests.test_articulation" name="test_g1_topology" time="4.019" /><testcase classname="tests.test_articulation" name="test_g1_mjcf_matches_urdf" time="0.359" /><testcase classname="tests.test_fk_yourdfpy" name="test_newton_fk_matches_yourdfpy[ur10]" time="2.070" /><testcase classname="tests.test_articulation" name="test_paper_robot_tangent_sizes[g1_hands-49]" time="0.041" /><testcase classname="tests.test_coupling" name="test_coupling_two_block_sets_of_other_widths" time="0.033" /><testcase classname="tests.test_articulation" name="test_paper_robot_tangent_sizes[h1-51]" time="0.036" /><testcase classname="tests.test_cuda_host_paths" name="test_module_cache_check_resolves_the_modules_own_block_size" time="0.006" /><testcase classname="tests.test_cuda_host_paths" name="test_free_memory_and_default_device_on_cuda" time="0.001" /><testcase classname="tests.test_cuda_host_paths" name="test_every_warp_name_in_the_code_exists" time="0.414" /><testcase classname="tests.test_coupling" name="test_bad_input_names_the_term_and_the_argument" time="0.001" /><testcase classname="tests.test_coupling" name="test_step_blocks_refuses_what_it_cannot_read" time="0.005" /><testcase classname="tests.test_articulation" name="test_bundled_quadruped_default" time="0.053" /><testcase classname="tests.test_cuda_host_paths" name="test_device_identity_and_cache_key_name_the_gpu_and_driver" time="0.003" /><testcase classname="tests.test_ik_adapter" name="test_lm_iterations_equal_native[thread per row]" time="0.593" /><testcase classname="tests.test_generated" name="test_generated_files_have_provenance_and_names[instance_blocks-True]" time="0.040" /><testcase classname="tests.test_generated" name="test_generated_files_have_provenance_and_names[cooperative-True]" time="0.031" /><testcase classname="tests.test_generated" name="test_generated_files_have_provenance_and_names[fused-False]" time="0.019" /><testcase classname="tests.test_articulation" name="test_body_name_errors" time="0.033" /><testcase classname="tests.test_ik_adapter" name="test_matched_accuracy_against_native[ur10-dense-paths]" time="0.799" /><testcase classname="tests.test_generated" name="test_generated_files_have_provenance_and_names[fused-True]" time="0.031" /><testcase classname="tests.test_ik_adapter" name="test_posture_pulls_redundant_joints_to_rest" time="0.783" /><testcase classname="tests.test_articulation" name="test_paper_robot_tangent_sizes[ur10-6]" time="0.053" /><testcase classname="tests.test_articulation" name="test_paper_robot_tangent_sizes[fr3-9]" time="0.065" /><testcase classname="tests.test_articulation" name="test_paper_robot_tangent_sizes[allegro-16]" time="0.035" /><testcase classname="tests.test_generated" name="test_writer_owns_indentation" time="0.000" /><testcase classname="tests.test_ik_adapter" name="test_new_trap_overrides_run" time="0.261" /><testcase classname="tests.test_coupling" name="test_block_tridiagonal_every_schedule[cyclic]" time="0.374" /><testcase classname="tests.test_ik_adapter" name="test_fewer_launch_iteration_equals_newtons_sequence_bitwise[ur10-links0]" time="0.305" /><testcase classname="tests.test_ik_adapter" name="test_default_configuration_by_robot_size" time="0.088" /><testcase classname="tests.test_ik_adapter" name="test_residuals_and_costs_equal_native" time="0.298" /><testcase classname="tests.test_coupling" name="test_every_layout_of_C[shared]" time="0.022" /><testcase classname="tests.test_coupling" name="test_every_layout_of_C[per-frame]" time="0.018" /><testcase classname="tests.test_ik_adapter" name="test_fewer_launch_iteration_equals_newtons_sequence_bitwise[g1-links1]" time="1.227" /><testcase classname="tests.test_ik_adapter" name="test_matched_accuracy_against_native[g1-tree-levels]" time="0.826" /><testcase classname="tests.test_ik_adapter" name="test_posture_rest_pose_is_read_at_every_solve" time="0.380" /><testcase classname="tests.test_coupling" name="test_every_layout_of_C[per-instance-element]" time="0.023" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-solver-positional-mixed]" time="0.776" /><testcase classname="tests.test_contact" name="test_inertia_problem_is_steels_matrix_and_solves_match_the_float64_oracle" time="0.897"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">rng = Generator(PCG64) at 0x7FBE03DEA880

    def test_inertia_problem_is_steels_matrix_and_solves_match_the_float64_oracle(rng):
        """After a substep: the group's ``H`` (assembled in float64 from the gathered inertias, subspaces
        and diagonal) equals Steel's ``H_by_size + diag(R)`` of a native solver on the same state (Steel's
        CRBA skipped the branch group: its own ``H_by_size`` stays zero), and the
        branch ``Y`` rows and accelerations equal the float64 solves with that ``H`` (poisoned first)."""
        scene = _scene("smoke")
&gt;       native, solver, _ = _substeps(scene, order="dense", schedule="levels")
                            ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:124: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fbe042c68d0&gt;
state = &lt;newton._src.sim.state.State object at 0x7fbe048599a0&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_ik_adapter" name="test_lm_iterations_equal_native[tiled]" time="0.691" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[tree-levels-anymal]" time="0.974"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'anymal', order = 'tree', schedule = 'levels', specialize = False

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fd4780af830&gt;
state = &lt;newton._src.sim.state.State object at 0x7fd4780663c0&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_ik_adapter" name="test_locked_joints_never_move_with_17_starts" time="0.642" /><testcase classname="tests.test_coupling" name="test_block_tridiagonal_fast_variants[dense]" time="0.121" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[dense-levels-anymal]" time="1.062"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'anymal', order = 'dense', schedule = 'levels', specialize = False

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7f9248523e00&gt;
state = &lt;newton._src.sim.state.State object at 0x7f901d44f800&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_coupling" name="test_block_tridiagonal_fast_variants[chrono]" time="0.068" /><testcase classname="tests.test_coupling" name="test_block_tridiagonal_fast_variants[cyclic]" time="0.091" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-optimizer-positional-autodiff]" time="0.368" /><testcase classname="tests.test_coupling" name="test_block_tridiagonal_every_schedule[dense]" time="0.495" /><testcase classname="tests.test_ik_adapter" name="test_matched_accuracy_against_native[g1-tree-instance_blocks]" time="0.513" /><testcase classname="tests.test_mujoco_inertia" name="test_inertia_problem_matches_mujoco_mass_matrix" time="0.352" /><testcase classname="tests.test_fk_yourdfpy" name="test_newton_fk_matches_yourdfpy[g1]" time="0.079" /><testcase classname="tests.test_contact" name="test_signature_is_steels_then_the_adapters_own" time="0.010" /><testcase classname="tests.test_ik_adapter" name="test_bad_inputs_fail_before_any_launch" time="0.054" /><testcase classname="tests.test_contact" name="test_bad_input_fails_before_any_launch" time="0.002" /><testcase classname="tests.test_contact" name="test_groups_it_cannot_serve_stay_native_and_say_why" time="0.241" /><testcase classname="tests.test_fk_yourdfpy" name="test_newton_fk_matches_yourdfpy[allegro]" time="0.043" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-optimizer-keyword]" time="1.281" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-optimizer-positional-analytic]" time="0.149" /><testcase classname="tests.test_ik_adapter" name="test_multistart_solve_captures_and_replays" time="0.800" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-solver-keyword-examples]" time="0.765" /><testcase classname="tests.test_ik_adapter" name="test_matched_accuracy_against_native[ur10-dense-cooperative]" time="0.684" /><testcase classname="tests.test_ik_adapter" name="test_refreshed_kinematics_are_fk_at_the_current_coordinates" time="0.284" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-optimizer-keyword]" time="0.867" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-solver-positional-mixed]" time="1.351" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-optimizer-positional-mixed]" time="0.312" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[tree-fused-smoke]" time="0.968"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'smoke', order = 'tree', schedule = 'fused', specialize = False

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fd45804fdd0&gt;
state = &lt;newton._src.sim.state.State object at 0x7fd4580c01d0&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_ik_adapter" name="test_matched_accuracy_against_native[ur10-tree-serial]" time="0.485" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[dense-serial+specialize-smoke]" time="0.793"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'smoke', order = 'dense', schedule = 'serial', specialize = True

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7f901ce3f9b0&gt;
state = &lt;newton._src.sim.state.State object at 0x7f901c604890&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-solver-keyword-examples]" time="1.730" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-optimizer-positional-autodiff]" time="14.121" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-optimizer-positional-autodiff]" time="3.341" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-solver-positional-autodiff]" time="0.359" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-solver-keyword-examples]" time="1.313" /><testcase classname="tests.test_ik_adapter" name="test_matched_accuracy_against_native[g1-tree-fused]" time="0.803" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[fr3-solver-positional-analytic]" time="0.330" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[dense-serial+specialize-anymal]" time="1.018"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'anymal', order = 'dense', schedule = 'serial', specialize = True

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7f901c278380&gt;
state = &lt;newton._src.sim.state.State object at 0x7f901c33b170&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-solver-keyword-examples]" time="1.209" /><testcase classname="tests.test_contact" name="test_branch_substeps_match_native[tree-fused-anymal]" time="0.950"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">scene_name = 'anymal', order = 'tree', schedule = 'fused', specialize = False

    @pytest.mark.slow
    @pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
    @pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
    def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
        scene = _scene(scene_name)
        options = {"order": order, "schedule": schedule, "specialize": specialize}
&gt;       native, ours, pairs = _substeps(scene, **options)
                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:67: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_contact.py:49: in _substeps
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT)
                         ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fd24d5677d0&gt;
state = &lt;newton._src.sim.state.State object at 0x7fd24d2bcb60&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_linearize" name="test_reach_orient_limit_smooth_slots[shared]" time="0.163" /><testcase classname="tests.test_linearize" name="test_reach_orient_limit_smooth_slots[per_instance_frame]" time="0.026" /><testcase classname="tests.test_linearize" name="test_free_block_samples_and_analytic_rows_match_autodiff" time="0.049" /><testcase classname="tests.test_linearize" name="test_fused_linearize_is_one_launch_equal_to_the_per_term_kernels[trajectory]" time="0.054" /><testcase classname="tests.test_linearize" name="test_fused_linearize_is_one_launch_equal_to_the_per_term_kernels[free_block]" time="0.180" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-optimizer-positional-autodiff]" time="4.933" /><testcase classname="tests.test_newton_forms" name="test_registry_returns_the_classes" time="0.011" /><testcase classname="tests.test_newton_forms" name="test_newtons_samplers_draw_as_in_iksolver[none-1]" time="0.367" /><testcase classname="tests.test_newton_forms" name="test_masks_and_locked_joints_combine_with_sampling_in_iksolverbranch" time="1.089" /><testcase classname="tests.test_newton_forms" name="test_signatures_are_newtons_then_the_adapters_own" time="0.001" /><testcase classname="tests.test_newton_forms" name="test_positional_arguments_bind_to_ikoptimizerlm_parameters" time="0.534" /><testcase classname="tests.test_newton_forms" name="test_newtons_samplers_draw_as_in_iksolver[gauss-3]" time="0.483" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-solver-positional-autodiff]" time="13.181" /><testcase classname="tests.test_newton_forms" name="test_newtons_samplers_draw_as_in_iksolver[uniform-3]" time="1.385" /><testcase classname="tests.test_contact" name="test_two_native_solvers_pass_the_gate_whatever_their_row_order" time="0.980"><failure message="IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1">rng = Generator(PCG64) at 0x7FD24C75D1C0

    @pytest.mark.slow
    def test_two_native_solvers_pass_the_gate_whatever_their_row_order(rng):
        """Two ``SolverSteel`` instances on the smoke scene, Steel's default (atomic) row reservation: the gate
        passes them, also with one side's rows permuted within each world, and fails a planted 1e-3 error."""
        from test_contact_gate import permuted
    
        scene = _scene("smoke")
        native, other = (STEEL(scene.model, articulation_constraint_max=ROWS) for _ in range(2))
&gt;       pairs = gate.lockstep(native, other, scene, SUBSTEPS, DT)
                ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_contact.py:86: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
../nb/newton_branch/adapters/contact/gate.py:167: in lockstep
    pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

solver = &lt;newton._src.solvers.steel.solver_steel.SolverSteel object at 0x7fd45804fa40&gt;
state = &lt;newton._src.sim.state.State object at 0x7fd24d2bdc70&gt;

    def substep_arrays(solver, state) -&gt; dict:
        """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
        slot order: per world the dense and free-body row counts; for the dense rows below the counts
        (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
        impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
        ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``."""
        count = solver._constraint_count.numpy().copy()
        Y = solver._Y_world.numpy()
        rows = np.arange(Y.shape[1])[None, :] &lt; count[:, None]
&gt;       out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
                                                                                              ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
               "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
               "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
E       IndexError: boolean index did not match indexed array along axis 1; size of axis is 64 but size of corresponding boolean axis is 1

../nb/newton_branch/adapters/contact/gate.py:33: IndexError</failure></testcase><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-solver-positional-autodiff]" time="4.903" /><testcase classname="tests.test_newton_forms" name="test_every_jacobian_mode_runs_the_adapters_overrides" time="1.039" /><testcase classname="tests.test_newton_forms" name="test_newtons_samplers_draw_as_in_iksolver[roberts-3]" time="0.487" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-solver-positional-autodiff]" time="3.164" /><testcase classname="tests.test_newton_forms" name="test_a_masked_free_root_keeps_its_pose_under_newtons_samplers" time="0.496" /><testcase classname="tests.test_objectives" name="test_user_objective_rows_equal_finite_differences" time="0.408" /><testcase classname="tests.test_newton_forms" name="test_a_d6_joint_masks_per_axis" time="0.029"><failure message="ValueError: IKOptimizerBranch: joint_dof_mask is on cuda:0; it must be on the model's device cpu">rng = Generator(PCG64) at 0x7F68250EC200

    def test_a_d6_joint_masks_per_axis(rng):
        """A D6 joint may be masked axis by axis (Newton allows it): the held axes get exactly-zero updates
        and keep their coordinates; the free axes reach what native reaches with the same mask."""
        model = _single_d6("cpu")
        n = 2
        target_pos = rng.uniform(-0.5, 0.5, (n, 1, 3)).astype(np.float32)
        axis = rng.standard_normal((n, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        angle = rng.uniform(0.2, 0.6, (n, 1))
        target_rot = np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=1).astype(np.float32)[:, None]
        mask_np = np.array([True, False, True, True, True, False])  # hold linear y and angular z
        q0 = np.zeros((n, model.joint_coord_count), np.float32)
        q0[:, [1, 5]] = rng.uniform(-0.3, 0.3, (n, 2))
        results = []
        for cls, extra in ((ik.IKOptimizerBranch, {"schedule": "levels"}), (nik.IKOptimizerLM, {})):
            objectives = ik.make_objectives(model, [0], target_pos, target_rot, limit_weight=None)
&gt;           opt = cls(model, n, objectives, 0.1, nik.IKJacobianType.ANALYTIC, joint_dof_mask=wp.array(mask_np, dtype=wp.bool), **extra)
                  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^

tests/test_newton_forms.py:418: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
../nb/newton_branch/adapters/ik/optimizer.py:468: in __init__
    mask = check_joint_dof_mask(model, joint_dof_mask, "IKOptimizerBranch")
           ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

model = &lt;newton._src.sim.model.Model object at 0x7f6824ca4920&gt;
joint_dof_mask = &lt;[AttributeError("'array' object has no attribute 'typecode'") raised in repr()] array object at 0x7f6824fd8b00&gt;
who = 'IKOptimizerBranch'

    def check_joint_dof_mask(model, joint_dof_mask, who: str) -&gt; np.ndarray | None:
        """The host copy of a Newton ``joint_dof_mask`` (bool ``[joint_dof_count]``, ``True`` = optimized,
        ``False`` = held: an exactly-zero update), checked as Newton checks it, with messages naming the
        argument and the joint; ``None`` for no mask.
    
        Raises:
            ValueError: Prefixed by ``who``: not a ``wp.array`` of dtype ``wp.bool``, a shape other than
                ``[joint_dof_count]``, another device than the model's, or a free / ball / distance joint
                masked partially (its rotation is a quaternion: Newton refuses that too).
        """
        if joint_dof_mask is None:
            return None
        n = model.joint_dof_count
        if not isinstance(joint_dof_mask, wp.array):
            raise ValueError(f"{who}: joint_dof_mask must be a wp.array of dtype wp.bool and shape [joint_dof_count] = [{n}] "
                             f"(True = optimized), got {type(joint_dof_mask).__name__}")
        if joint_dof_mask.dtype != wp.bool:
            raise ValueError(f"{who}: joint_dof_mask has dtype {getattr(joint_dof_mask.dtype, '__name__', joint_dof_mask.dtype)}; "
                             f"it must be wp.bool (True = optimized, Newton's convention)")
        if joint_dof_mask.ndim != 1 or joint_dof_mask.shape[0] != n:
            raise ValueError(f"{who}: joint_dof_mask has shape {tuple(joint_dof_mask.shape)}; it must be [joint_dof_count] = [{n}] "
                             f"(one entry per dof, in Newton's joint_qd order)")
        if joint_dof_mask.device != model.device:
&gt;           raise ValueError(f"{who}: joint_dof_mask is on {joint_dof_mask.device}; it must be on the model's device {model.device}")
E           ValueError: IKOptimizerBranch: joint_dof_mask is on cuda:0; it must be on the model's device cpu

../nb/newton_branch/adapters/ik/model.py:131: ValueError</failure></testcase><testcase classname="tests.test_newton_forms" name="test_bad_input_fails_before_any_launch" time="0.167" /><testcase classname="tests.test_objectives" name="test_collision_rows_equal_finite_differences" time="2.079" /><testcase classname="tests.test_objectives" name="test_user_objective_matched_accuracy_against_native_autodiff[g1-links1-left_wrist_yaw_link]" time="3.492" /><testcase classname="tests.test_newton_forms" name="test_no_dense_jacobian_and_newtons_paths_still_run" time="0.819" /><testcase classname="tests.test_newton_rows" name="test_rows_match_newton_analytic_objectives[ur10-links0]" time="0.212" /><testcase classname="tests.test_newton_rows" name="test_rows_match_newton_analytic_objectives[g1-links1]" time="0.179" /><testcase classname="tests.test_newton_forms" name="test_newtons_samplers_draw_as_in_iksolver[uniform-2]" time="0.531" /><testcase classname="tests.test_objectives" name="test_g1_obstacle_example_keeps_its_clearances" time="7.487" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-optimizer-positional-analytic]" time="0.732" /><testcase classname="tests.test_objectives" name="test_bad_objectives_fail_before_any_launch" time="0.020" /><testcase classname="tests.test_newton_forms" name="test_protocol_sampler_is_the_same_for_both_solvers" time="0.325" /><testcase classname="tests.test_objectives" name="test_objectives_group_into_terms_on_distinct_samples" time="0.014" /><testcase classname="tests.test_objectives" name="test_look_at_example_runs" time="0.369" /><testcase classname="tests.test_newton_forms" name="test_joint_dof_mask_holds_dofs_exactly_and_equals_locked_joints" time="0.917" /><testcase classname="tests.test_response" name="test_response_blocks_every_schedule[tree]" time="3.937" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-optimizer-positional-mixed]" time="0.764" /><testcase classname="tests.test_objectives" name="test_user_objective_matched_accuracy_against_native_autodiff[ur10-links0-wrist_3_link]" time="1.363" /><testcase classname="tests.test_response" name="test_response_blocks_replay_from_a_capture" time="0.166" /><testcase classname="tests.test_response" name="test_response_blocks_refuse_bad_input" time="0.041" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-optimizer-keyword]" time="0.659" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-solver-positional-analytic]" time="0.812" /><testcase classname="tests.test_solver" name="test_a_plan_holds_no_arrays_and_compiles_against_any_problem_of_its_structure" time="0.682" /><testcase classname="tests.test_solver" name="test_g1_every_schedule[dense]" time="154.060" /><testcase classname="tests.test_solver" name="test_split_factors_match_the_oracle_within_the_budget[cyclic]" time="1.060" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-optimizer-positional-analytic]" time="1.026" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[allegro-solver-positional-mixed]" time="0.669" /><testcase classname="tests.test_generated" name="test_generated_files_import_and_compile_in_a_fresh_process[instance_blocks-True]" time="14.286" /><testcase classname="tests.test_solver" name="test_random_trees_every_plan_and_schedule" time="272.793" /><testcase classname="tests.test_objectives" name="test_self_collision_keeps_crossed_arms_apart" time="2.828" /><testcase classname="tests.test_solver" name="test_g1_trajectory_cyclic_front_as_a_split_factor" time="12.294" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-solver-positional-analytic]" time="1.109" /><testcase classname="tests.test_solver" name="test_split_factor_with_several_row_blocks" time="0.912" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[g1-optimizer-positional-mixed]" time="1.054" /><testcase classname="tests.test_solver" name="test_capture_and_replay_on_cpu[serial-True]" time="0.091" /><testcase classname="tests.test_solver" name="test_pivot_flags_mark_exactly_the_singular_instances" time="0.714" /><testcase classname="tests.test_solver" name="test_report_states_the_schedule_before_any_launch" time="0.081" /><testcase classname="tests.test_solver" name="test_inertia_problem_with_by_reference_coefficients[dense]" time="1.132" /><testcase classname="tests.test_solver" name="test_compile_refuses_bad_input" time="0.007" /><testcase classname="tests.test_response" name="test_response_blocks_every_schedule[dense]" time="2.340" /><testcase classname="tests.test_solver" name="test_inertia_problem_with_by_reference_coefficients[tree]" time="1.325" /><testcase classname="tests.test_solver" name="test_capture_and_replay_on_cpu[levels-False]" time="0.064" /><testcase classname="tests.test_solver" name="test_paper_robots_every_plan_and_schedule[anymal]" time="106.747" /><testcase classname="tests.test_objectives" name="test_world_collision_keeps_links_outside_an_obstacle" time="0.805" /><testcase classname="tests.test_solver" name="test_paper_robots_every_plan_and_schedule[ur10]" time="1.556" /><testcase classname="tests.test_solver" name="test_paper_robots_every_plan_and_schedule[fr3]" time="40.122" /><testcase classname="tests.test_solver" name="test_paper_robots_every_plan_and_schedule[h1]" time="276.679"><failure message="RuntimeError: Error launching kernel: step_kernel on device cuda:0: Warp CUDA error 2: out of memory (in function wp_cuda_launch_kernel, /builds/omniverse/warp/warp/native/warp.cu:5931)">name = 'h1', rng = Generator(PCG64) at 0x7F680409B4C0

    @pytest.mark.slow
    @pytest.mark.parametrize("name", ["ur10", "fr3", "allegro", "anymal", "g1_hands", "h1"])
    def test_paper_robots_every_plan_and_schedule(name, rng):
        from conftest import robot as shipped_robot
    
        from newton_branch.apps.problems import default_end_effectors
    
        robot = shipped_robot(name)
        prob, u, x, a = build_problem(robot, 2, None, rng, list(default_end_effectors(robot))[:4])
        for order in ("tree", "dense"):
&gt;           check_against_oracle(prob, u, a, None, getattr(br.order, order)(u))

tests/test_solver.py:452: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_solver.py:157: in check_against_oracle
    got = run_poisoned(solver, u, decrement)
          ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
tests/test_solver.py:127: in run_poisoned
    step = solver.step()
           ^^^^^^^^^^^^^
../nb/newton_branch/runtime/solver.py:186: in step
    self.driver.run(self.rows.no_inject, self._no_rhs, self._one_column, refactor=True, down=True)
../nb/newton_branch/runtime/drivers/specialized.py:54: in run
    wp.launch(kernel, dim=dim, block_dim=block_dim, device=fa.device, inputs=inputs)
../site/warp/_src/context.py:12337: in launch
    _raise_cuda_launch_error(kernel, device, hooks, False)
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

kernel = &lt;warp._src.context.Kernel object at 0x7f6825c33410&gt;, device = 'cuda:0'
hooks = &lt;warp._src.context.KernelHooks object at 0x7f651405cb60&gt;
adjoint = False

    def _raise_cuda_launch_error(kernel: Kernel, device: Device, hooks: KernelHooks, adjoint: bool) -&gt; None:
        """Raise a RuntimeError describing a failed CUDA kernel launch.
    
        Call only on the failure path (``if wp_cuda_launch_kernel(...):``) so the
        success path -- the overwhelming majority of launches -- never enters this
        function. The seven call sites must keep the launch+raise inlined and in sync.
    
        A kernel whose dynamic shared memory could not be configured fails every launch, since
        the same byte count goes to ``cuLaunchKernel``. The load-time warning fires only once
        because hooks are cached, so this is the only diagnostic from the second launch onward.
        """
        direction = "backward" if adjoint else "forward"
        shortfall = hooks.backward_smem_shortfall if adjoint else hooks.forward_smem_shortfall
        if shortfall is not None:
            raise RuntimeError(
                f"Error launching kernel: {kernel.key} on device {device}: the {direction} kernel requests "
                f"{hooks.backward_smem_bytes if adjoint else hooks.forward_smem_bytes} bytes of dynamic shared "
                f"memory, {shortfall}. {_SMEM_MITIGATION_MSG}"
            )
    
        err = runtime.get_error_string()
&gt;       raise RuntimeError(f"Error launching kernel: {kernel.key} on device {device}: {err}")
E       RuntimeError: Error launching kernel: step_kernel on device cuda:0: Warp CUDA error 2: out of memory (in function wp_cuda_launch_kernel, /builds/omniverse/warp/warp/native/warp.cu:5931)

../site/warp/_src/context.py:11346: RuntimeError</failure></testcase><testcase classname="tests.test_response" name="test_a_subset_of_bodies_by_name_and_the_welded_body" time="0.035" /><testcase classname="tests.test_solver" name="test_multi_column_solves_and_step_twists[dense-1]" time="0.487" /><testcase classname="tests.test_solver" name="test_solve_adds_the_response_right_hand_side[dense]" time="0.409" /><testcase classname="tests.test_response" name="test_response_blocks_fast_variants[tree]" time="0.223" /><testcase classname="tests.test_solver" name="test_multi_column_solves_and_step_twists[tree-2]" time="0.292" /><testcase classname="tests.test_response" name="test_response_blocks_fast_variants[dense]" time="0.138" /><testcase classname="tests.test_solver" name="test_multi_column_solves_and_step_twists[tree-1]" time="0.583" /><testcase classname="tests.test_solver" name="test_report_states_cold_and_warm_module_loads" time="5.102" /><testcase classname="tests.test_solver" name="test_multi_column_solves_and_step_twists[dense-3]" time="0.180" /><testcase classname="tests.test_solver" name="test_instance_blocks_barrier_program_on_cpu_fibers[True]" time="0.000"><skipped type="pytest.skip" message="Warp's cooperative CPU blocks (fibers)">/tmp/nbtests/tests/test_solver.py:582: Warp's cooperative CPU blocks (fibers)</skipped></testcase><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[serial-False]" time="0.110" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[serial-True]" time="0.102" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[levels-False]" time="0.070" /><testcase classname="tests.test_solver" name="test_vec4_arrays_bind_by_reference_to_quat_arguments" time="0.063" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[paths-False]" time="0.073" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[instance_blocks-False]" time="0.088" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[instance_blocks-True]" time="0.110" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[cooperative-False]" time="0.077" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[cooperative-True]" time="0.091" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[fused-False]" time="0.089" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_through_dof_rows[fused-True]" time="0.115" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_over_frames[dense]" time="0.150" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_over_frames[cyclic]" time="0.154" /><testcase classname="tests.test_solver" name="test_dofs_only_solves_over_frames[chrono]" time="0.105" /><testcase classname="tests.test_solver" name="test_dof_rows_and_resolve_refuse_bad_input" time="0.024" /><testcase classname="tests.test_solver" name="test_dof_rows_solve_is_capturable_and_one_column" time="0.088" /><testcase classname="tests.test_trajectory" name="test_linear_problem_lands_on_the_least_squares_optimum[branch-cyclic-fused]" time="0.278" /><testcase classname="tests.test_trajectory" name="test_linear_problem_lands_on_the_least_squares_optimum[dense]" time="1.058" /><testcase classname="tests.test_trajectory" name="test_linear_problem_lands_on_the_least_squares_optimum[branch-chrono-fused]" time="0.171" /><testcase classname="tests.test_trajectory" name="test_linear_problem_lands_on_the_least_squares_optimum[branch-cyclic-cooperative]" time="0.235" /><testcase classname="tests.test_trajectory" name="test_assembly_matches_a_float64_assembly" time="0.042" /><testcase classname="tests.test_trajectory" name="test_banded_solve_passes_the_linear_solve_gate[dense]" time="0.905" /><testcase classname="tests.test_trajectory" name="test_linear_problem_lands_on_the_least_squares_optimum[branch-chrono-cooperative]" time="0.249" /><testcase classname="tests.test_trajectory" name="test_banded_solve_passes_the_linear_solve_gate[branch-chrono-fused]" time="0.092" /><testcase classname="tests.test_trajectory" name="test_banded_solve_passes_the_linear_solve_gate[branch-chrono-cooperative]" time="0.089" /><testcase classname="tests.test_trajectory" name="test_banded_solve_passes_the_linear_solve_gate[branch-cyclic-cooperative]" time="0.107" /><testcase classname="tests.test_trajectory" name="test_banded_solve_passes_the_linear_solve_gate[branch-cyclic-fused]" time="2.101" /><testcase classname="tests.test_trajectory" name="test_branch_takes_dense_steps[ur10]" time="3.674" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-optimizer-positional-analytic]" time="0.808" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-solver-positional-analytic]" time="0.611" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-optimizer-positional-mixed]" time="0.648" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-solver-positional-mixed]" time="0.569" /><testcase classname="tests.test_newton_forms" name="test_newton_forms_pass_the_gate_against_native[h1-optimizer-keyword]" time="0.393" /><testcase classname="tests.test_trajectory" name="test_branch_takes_dense_steps[g1]" time="160.084" /><testcase classname="tests.test_trajectory" name="test_bad_input_fails_before_any_launch" time="0.033" /><testcase classname="tests.test_trajectory" name="test_gated_problems_cover_small_batches_and_sample_large_ones" time="0.001" /><testcase classname="tests.test_tune" name="test_every_candidate_name_parses_back_to_itself[False]" time="0.001" /><testcase classname="tests.test_tune" name="test_every_candidate_name_parses_back_to_itself[True]" time="0.001" /><testcase classname="tests.test_tune" name="test_bad_configuration_names_say_what_is_wrong[tree-spell it]" time="0.001" /><testcase classname="tests.test_tune" name="test_bad_configuration_names_say_what_is_wrong[tree/levels+specialize-+specialize needs]" time="0.001" /><testcase classname="tests.test_tune" name="test_bad_configuration_names_say_what_is_wrong[tree/serial@64-tile schedules]" time="0.001" /><testcase classname="tests.test_tune" name="test_bad_configuration_names_say_what_is_wrong[sparse/serial-order 'sparse']" time="0.001" /><testcase classname="tests.test_tune" name="test_bad_configuration_names_say_what_is_wrong[tree/fused@x-not a block size]" time="0.001" /><testcase classname="tests.test_tune" name="test_bad_configuration_names_say_what_is_wrong[tree/serial+fast-spell it]" time="0.001" /><testcase classname="tests.test_tune" name="test_a_fit_recovers_an_exact_law" time="0.001" /><testcase classname="tests.test_tune" name="test_the_shipped_model_is_the_fit_of_the_committed_maps" time="0.016" /><testcase classname="tests.test_tune" name="test_rank_puts_predicted_configurations_first" time="0.001" /><testcase classname="tests.test_tune" name="test_cache_round_trip_and_nearest_cell" time="0.002" /><testcase classname="tests.test_tune" name="test_a_corrupt_or_foreign_cache_is_ignored_with_a_warning[{not json-not readable as JSON]" time="0.002" /><testcase classname="tests.test_tune" name="test_a_corrupt_or_foreign_cache_is_ignored_with_a_warning[{&quot;format&quot;: &quot;someone else's cache&quot;, &quot;version&quot;: 1, &quot;entries&quot;: []}-not a newton-branch tuning cache]" time="0.002" /><testcase classname="tests.test_tune" name="test_a_corrupt_or_foreign_cache_is_ignored_with_a_warning[[1, 2, 3]-not a newton-branch tuning cache]" time="0.002" /><testcase classname="tests.test_tune" name="test_a_corrupt_or_foreign_cache_is_ignored_with_a_warning[{&quot;format&quot;: &quot;newton-branch tuning cache&quot;, &quot;version&quot;: 99, &quot;entries&quot;: []}-version 99]" time="0.002" /><testcase classname="tests.test_tune" name="test_a_corrupt_or_foreign_cache_is_ignored_with_a_warning[{&quot;format&quot;: &quot;newton-branch tuning cache&quot;, &quot;version&quot;: 1, &quot;entries&quot;: [{&quot;key&quot;: {&quot;rows&quot;: 3}, &quot;winner&quot;: &quot;tree/levels&quot;}]}-malformed]" time="0.002" /><testcase classname="tests.test_tune" name="test_choose_given_then_tuned_then_cost_model_then_rule" time="0.003" /><testcase classname="tests.test_tune" name="test_the_structure_key_is_one_for_every_batch" time="0.003" /><testcase classname="tests.test_tune" name="test_auto_reads_the_cache_and_says_so" time="6.971" /><testcase classname="tests.test_solver" name="test_instance_blocks_barrier_program_on_cpu_fibers[False]" time="0.000"><skipped type="pytest.skip" message="Warp's cooperative CPU blocks (fibers)">/tmp/nbtests/tests/test_solver.py:582: Warp's cooperative CPU blocks (fibers)</skipped></testcase><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv1-budget -1.0]" time="0.014" /><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv2-a trajectory has at least 2 frames]" time="0.010" /><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv3-trajectory configuration 'tree/serial']" time="0.007" /><testcase classname="tests.test_trajectory" name="test_a_whole_solve_captures_and_replays[dense]" time="1.245" /><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv4-+specialize needs]" time="0.033" /><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv6-no_such_link]" time="0.038" /><testcase classname="tests.test_tune" name="test_tune_then_ik_uses_the_cached_winner" time="123.896" /><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv5-give --batch]" time="0.018" /><testcase classname="tests.test_tune" name="test_pruning_by_predicted_compile_time_of_the_generated_text[ur10-True]" time="0.015" /><testcase classname="tests.test_tune" name="test_pruning_by_predicted_compile_time_of_the_generated_text[h1-False]" time="0.066" /><testcase classname="tests.test_trajectory" name="test_fixed_frames_are_bitwise_and_a_batch_equals_its_problems_one_by_one" time="0.187" /><testcase classname="tests.test_solver" name="test_tile_schedules_refuse_a_budget_nothing_fits" time="0.015" /><testcase classname="tests.test_generated" name="test_generated_files_import_and_compile_in_a_fresh_process[cooperative-True]" time="8.466" /><testcase classname="tests.test_tune" name="test_tune_refuses_bad_input_before_compiling[argv0-batches [0]]" time="0.009" /><testcase classname="tests.test_generated" name="test_generated_files_import_and_compile_in_a_fresh_process[fused-False]" time="8.525" /><testcase classname="tests.test_generated" name="test_generated_files_import_and_compile_in_a_fresh_process[fused-True]" time="10.029" /><testcase classname="tests.test_generated" name="test_a_residual_no_process_can_import_is_named_in_the_header" time="0.023" /><testcase classname="tests.test_solver" name="test_paper_robots_every_plan_and_schedule[allegro]" time="12.505" /><testcase classname="tests.test_solver" name="test_paper_robots_every_plan_and_schedule[g1_hands]" time="90.774"><failure message="RuntimeError: Error launching kernel: step_kernel on device cuda:0: Warp CUDA error 2: out of memory (in function wp_cuda_launch_kernel, /builds/omniverse/warp/warp/native/warp.cu:5931)">name = 'g1_hands', rng = Generator(PCG64) at 0x7F73AED85A80

    @pytest.mark.slow
    @pytest.mark.parametrize("name", ["ur10", "fr3", "allegro", "anymal", "g1_hands", "h1"])
    def test_paper_robots_every_plan_and_schedule(name, rng):
        from conftest import robot as shipped_robot
    
        from newton_branch.apps.problems import default_end_effectors
    
        robot = shipped_robot(name)
        prob, u, x, a = build_problem(robot, 2, None, rng, list(default_end_effectors(robot))[:4])
        for order in ("tree", "dense"):
&gt;           check_against_oracle(prob, u, a, None, getattr(br.order, order)(u))

tests/test_solver.py:452: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_solver.py:157: in check_against_oracle
    got = run_poisoned(solver, u, decrement)
          ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
tests/test_solver.py:127: in run_poisoned
    step = solver.step()
           ^^^^^^^^^^^^^
../nb/newton_branch/runtime/solver.py:186: in step
    self.driver.run(self.rows.no_inject, self._no_rhs, self._one_column, refactor=True, down=True)
../nb/newton_branch/runtime/drivers/specialized.py:54: in run
    wp.launch(kernel, dim=dim, block_dim=block_dim, device=fa.device, inputs=inputs)
../site/warp/_src/context.py:12337: in launch
    _raise_cuda_launch_error(kernel, device, hooks, False)
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

kernel = &lt;warp._src.context.Kernel object at 0x7f71af949f40&gt;, device = 'cuda:0'
hooks = &lt;warp._src.context.KernelHooks object at 0x7f736068fe00&gt;
adjoint = False

    def _raise_cuda_launch_error(kernel: Kernel, device: Device, hooks: KernelHooks, adjoint: bool) -&gt; None:
        """Raise a RuntimeError describing a failed CUDA kernel launch.
    
        Call only on the failure path (``if wp_cuda_launch_kernel(...):``) so the
        success path -- the overwhelming majority of launches -- never enters this
        function. The seven call sites must keep the launch+raise inlined and in sync.
    
        A kernel whose dynamic shared memory could not be configured fails every launch, since
        the same byte count goes to ``cuLaunchKernel``. The load-time warning fires only once
        because hooks are cached, so this is the only diagnostic from the second launch onward.
        """
        direction = "backward" if adjoint else "forward"
        shortfall = hooks.backward_smem_shortfall if adjoint else hooks.forward_smem_shortfall
        if shortfall is not None:
            raise RuntimeError(
                f"Error launching kernel: {kernel.key} on device {device}: the {direction} kernel requests "
                f"{hooks.backward_smem_bytes if adjoint else hooks.forward_smem_bytes} bytes of dynamic shared "
                f"memory, {shortfall}. {_SMEM_MITIGATION_MSG}"
            )
    
        err = runtime.get_error_string()
&gt;       raise RuntimeError(f"Error launching kernel: {kernel.key} on device {device}: {err}")
E       RuntimeError: Error launching kernel: step_kernel on device cuda:0: Warp CUDA error 2: out of memory (in function wp_cuda_launch_kernel, /builds/omniverse/warp/warp/native/warp.cu:5931)

../site/warp/_src/context.py:11346: RuntimeError</failure></testcase><testcase classname="tests.test_tune" name="test_pruning_by_compile_time_and_plan_storage" time="0.001" /><testcase classname="tests.test_solver" name="test_split_factors_match_the_oracle_within_the_budget[chrono]" time="0.267" /><testcase classname="tests.test_trajectory" name="test_a_whole_solve_captures_and_replays[branch-cyclic-fused]" time="0.465" /><testcase classname="tests.test_solver" name="test_g1_every_schedule[tree]" time="83.923"><failure message="RuntimeError: Error launching kernel: step_kernel on device cuda:0: Warp CUDA error 2: out of memory (in function wp_cuda_launch_kernel, /builds/omniverse/warp/warp/native/warp.cu:5931)">g1 = Articulation(parent=(-1, 0, 1, 2, 3, 4, 5, 0, 7, 8, 9, 10, 11, 0, 13, 14, 15, 16, 17, 18, 19, 20, 21, 15, 23, 24, 25, ...rt=(0, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34))
order = 'tree', rng = Generator(PCG64) at 0x7F5028409D20

    @pytest.mark.parametrize("order", ["tree", "dense"])
    def test_g1_every_schedule(g1, order, rng):
        ees = [g1.body_index(n) for n in ("left_wrist_yaw_link", "right_wrist_yaw_link", "left_ankle_roll_link", "right_ankle_roll_link")]
        prob, u, x, a = build_problem(g1, 3, None, rng, ees)
&gt;       check_against_oracle(prob, u, a, 0.5, getattr(br.order, order)(u))

tests/test_solver.py:264: 
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 
tests/test_solver.py:157: in check_against_oracle
    got = run_poisoned(solver, u, decrement)
          ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^
tests/test_solver.py:127: in run_poisoned
    step = solver.step()
           ^^^^^^^^^^^^^
../nb/newton_branch/runtime/solver.py:186: in step
    self.driver.run(self.rows.no_inject, self._no_rhs, self._one_column, refactor=True, down=True)
../nb/newton_branch/runtime/drivers/specialized.py:54: in run
    wp.launch(kernel, dim=dim, block_dim=block_dim, device=fa.device, inputs=inputs)
../site/warp/_src/context.py:12337: in launch
    _raise_cuda_launch_error(kernel, device, hooks, False)
_ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ 

kernel = &lt;warp._src.context.Kernel object at 0x7f4a98dac260&gt;, device = 'cuda:0'
hooks = &lt;warp._src.context.KernelHooks object at 0x7f4a98172c00&gt;
adjoint = False

    def _raise_cuda_launch_error(kernel: Kernel, device: Device, hooks: KernelHooks, adjoint: bool) -&gt; None:
        """Raise a RuntimeError describing a failed CUDA kernel launch.
    
        Call only on the failure path (``if wp_cuda_launch_kernel(...):``) so the
        success path -- the overwhelming majority of launches -- never enters this
        function. The seven call sites must keep the launch+raise inlined and in sync.
    
        A kernel whose dynamic shared memory could not be configured fails every launch, since
        the same byte count goes to ``cuLaunchKernel``. The load-time warning fires only once
        because hooks are cached, so this is the only diagnostic from the second launch onward.
        """
        direction = "backward" if adjoint else "forward"
        shortfall = hooks.backward_smem_shortfall if adjoint else hooks.forward_smem_shortfall
        if shortfall is not None:
            raise RuntimeError(
                f"Error launching kernel: {kernel.key} on device {device}: the {direction} kernel requests "
                f"{hooks.backward_smem_bytes if adjoint else hooks.forward_smem_bytes} bytes of dynamic shared "
                f"memory, {shortfall}. {_SMEM_MITIGATION_MSG}"
            )
    
        err = runtime.get_error_string()
&gt;       raise RuntimeError(f"Error launching kernel: {kernel.key} on device {device}: {err}")
E       RuntimeError: Error launching kernel: step_kernel on device cuda:0: Warp CUDA error 2: out of memory (in function wp_cuda_launch_kernel, /builds/omniverse/warp/warp/native/warp.cu:5931)

../site/warp/_src/context.py:11346: RuntimeError</failure></testcase><testcase classname="tests.test_solver" name="test_solve_adds_the_response_right_hand_side[tree]" time="39.009" /></testsuite></testsuites>