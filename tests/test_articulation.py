"""Articulation.from_newton and robot loading: topology, names, loop closures, malformed files."""

from __future__ import annotations

import pytest
from conftest import robot

import newton_branch as br
from newton_branch.apps.robots import load_robot


def test_g1_topology(g1):
    assert g1.n_bodies == 30
    assert g1.n_dofs == 35
    assert g1.roots == (0,) and g1.dof_width[0] == 6 and g1.joint_types[0] == "free"
    assert sorted(set(g1.dof_width[1:])) == [1]
    assert max(g1.depth) == 11
    assert g1.body_index("left_wrist_yaw_link") == g1.body_index(g1.body_names[g1.body_index("left_wrist_yaw_link")])
    # postorder: children before parents, every body once
    seen = set()
    for b in g1.postorder:
        assert all(c in seen for c in g1.children[b])
        seen.add(b)
    assert len(seen) == 30


def test_g1_mjcf_matches_urdf(g1):
    mj = robot("g1_mjcf")  # the MJCF has its own <freejoint>
    assert mj.n_bodies == g1.n_bodies and mj.n_dofs == g1.n_dofs
    assert [g1.short_name(b) for b in g1.postorder] == [mj.short_name(b) for b in mj.postorder]


@pytest.mark.parametrize("name,dofs", [("ur10", 6), ("fr3", 9), ("allegro", 16), ("anymal", 18), ("g1_hands", 49), ("h1", 51)])
def test_paper_robot_tangent_sizes(name, dofs):
    assert robot(name).n_dofs == dofs


def test_bundled_quadruped_default():
    robot = load_robot(None).articulation
    assert robot.n_bodies == 12 and robot.n_dofs == 12


def test_body_name_errors(g1):
    with pytest.raises(ValueError, match="no body named 'left_wrist'.*did you mean"):
        g1.body_index("left_wrist")
    with pytest.raises(IndexError, match="out of range"):
        g1.body_index(30)


def test_loop_closing_joint_is_rejected():
    import newton

    b = newton.ModelBuilder()
    links = [b.add_link() for _ in range(3)]
    b.add_joint_revolute(-1, links[0], axis=(0, 0, 1), label="j0")
    b.add_joint_revolute(links[0], links[1], axis=(0, 0, 1), label="j1")
    b.add_joint_revolute(links[1], links[2], axis=(0, 0, 1), label="j2")
    b.add_articulation([0, 1, 2])
    b.add_joint_revolute(links[0], links[2], axis=(0, 0, 1), label="loop_joint")
    model = b.finalize(device="cpu")
    with pytest.raises(NotImplementedError, match="loop_joint.*closes a kinematic loop"):
        br.Articulation.from_newton(model)


@pytest.mark.parametrize(
    "text,match",
    [
        ("<robot name='r'><link name='a'></robot>", "not well-formed XML"),
        ("<notarobot/>", "root element is <robot>"),
        ("<robot name='r'><joint name='j' type='revolute'><parent link='nope'/><child link='gone'/></joint></robot>", "could not be imported"),
    ],
)
def test_malformed_robot_file(tmp_path, text, match):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_robot(str(path))


def test_missing_robot_file_and_unknown_name(monkeypatch):
    """Both fail before Newton imports anything: a path says it does not exist, a name lists the shipped robots."""
    import newton

    def no_builder(*args, **kwargs):
        raise AssertionError("a model was built")

    monkeypatch.setattr(newton, "ModelBuilder", no_builder)
    with pytest.raises(ValueError, match=r"robot file '/nonexistent/robot.urdf' does not exist \(looked at /nonexistent/robot.urdf\)"):
        load_robot("/nonexistent/robot.urdf")
    with pytest.raises(ValueError, match="no robot named 'g2': the shipped robots are ur10, fr3, allegro, anymal, g1, g1_mjcf, "
                                         "g1_hands, g1_hands_mjcf, h1"):
        load_robot("g2")


def test_articulation_validation():
    with pytest.raises(ValueError, match="widths are 0..6"):
        br.Articulation(parent=(-1, 0), dof_width=(1, 7))
    with pytest.raises(ValueError, match="parent 5"):
        br.Articulation(parent=(-1, 5), dof_width=(1, 1))
    with pytest.raises(NotImplementedError, match="cycle"):
        br.Articulation(parent=(1, 0), dof_width=(1, 1))
