"""Bad input gets a clear error naming the term, argument or block, and leaves no partial state."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import newton_branch as br
from newton_branch.apps.problems import limit, reach, smooth


@pytest.fixture
def chain():
    robot = br.Articulation(parent=(-1, 0, 1), dof_width=(1, 1, 1), body_names=("base", "arm", "hand"))
    u = br.tangents(robot, instances=4, frames=3)
    x = br.twists(u)
    return robot, u, x, br.Problem()


def test_slices_out_of_range(chain):
    _, u, x, _ = chain
    with pytest.raises(IndexError, match="element 3 out of range 0..2"):
        x[3]
    with pytest.raises(IndexError, match="frame 7 out of range 0..2"):
        u.dofs[:, 7]
    with pytest.raises(ValueError, match="no body named 'hnd'.*'hand'"):
        x["hnd"]
    with pytest.raises(IndexError, match="selects nothing"):
        u.dofs[:, 5:]
    single = br.tangents(chain[0])
    with pytest.raises(IndexError, match="no frame axis"):
        br.twists(single)[0, 1]
    assert x["hand"].elements == (2,) and u.dofs[:, 1:].frames == (1, 2)


def test_residual_types_must_match_samples(chain):
    _, u, x, prob = chain
    tgt = np.zeros((4, 3, 1, 3), np.float32)
    with pytest.raises(TypeError, match=r"term 'reach': argument 'b' is annotated br.Body but is bound to u.dofs.*dof samples"):
        prob.add(reach, b=u.dofs[0], target=tgt, offset=(0.0, 0.0, 0.0))
    with pytest.raises(TypeError, match=r"term 'limit': argument 'd' is annotated br.Dof but is bound to x\[hand"):
        prob.add(limit, d=x["hand"], lo=-1.0, hi=1.0)
    with pytest.raises(TypeError, match=r"argument 'target' is a value \(wp.vec3\) but is bound to the block slice x\[arm; frames 0:3\]"):
        prob.add(reach, b=x["hand"], target=x["arm"], offset=(0.0, 0.0, 0.0))
    assert prob.terms == ()


def test_bindings_missing_extra_and_counts(chain):
    _, u, x, prob = chain
    with pytest.raises(TypeError, match="missing binding for 'offset'"):
        prob.add(reach, b=x["hand"], target=np.zeros(3, np.float32))
    with pytest.raises(TypeError, match="has no parameter 'gain'"):
        prob.add(limit, d=u.dofs, lo=-1.0, hi=1.0, gain=2.0)
    with pytest.raises(ValueError, match=r"'a' \(u.dofs\[.*\]\) has 3 x 2, 'b' \(u.dofs\[.*\]\) has 2 x 2"):
        prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[1:, 1:], inv_dt=30.0)
    assert prob.terms == ()


def test_value_shapes_and_dtypes(chain):
    _, u, x, prob = chain
    hands = x[["arm", "hand"]]
    with pytest.raises(ValueError, match=r"argument 'target': shape \(5, 3\) does not fit; allowed shapes: \(3,\) or \(2, 3\) or \(3, 2, 3\) or \(4, 3, 2, 3\)"):
        prob.add(reach, b=hands, target=np.zeros((5, 3), np.float32), offset=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"shape \(2, 4\) must end in \(3,\)"):
        prob.add(reach, b=hands, target=np.zeros((2, 4), np.float32), offset=(0.0, 0.0, 0.0))
    with pytest.raises(TypeError, match="expected a float array, got dtype int64"):
        prob.add(reach, b=hands, target=np.zeros((2, 3), np.int64), offset=(0.0, 0.0, 0.0))
    with pytest.raises(TypeError, match=r"wp.array of dtype wp.vec4 does not match wp.vec3"):
        prob.add(reach, b=hands, target=wp.zeros((4, 3, 2), dtype=wp.vec4, device="cpu"), offset=(0.0, 0.0, 0.0))
    with pytest.raises(TypeError, match="annotated wp.vec3 .* a scalar 1.0 does not fit"):
        prob.add(reach, b=hands, target=np.zeros((2, 3), np.float32), offset=1.0)
    with pytest.raises(ValueError, match=r"offset' is annotated wp.vec3 \(shape \(3,\)\)"):
        prob.add(reach, b=hands, target=np.zeros((2, 3), np.float32), offset=wp.vec2(0.0, 0.0))
    assert prob.terms == ()
    t = prob.add(reach, b=hands, target=wp.zeros((4, 3, 2), dtype=wp.vec3, device="cpu"), offset=wp.vec3(0.0, 0.0, 0.1))
    assert t.name == "reach" and prob.add(reach, b=hands, target=np.zeros((3, 2, 3)), offset=(0, 0, 0)).name == "reach#2"


def test_weights(chain):
    _, u, x, prob = chain
    with pytest.raises(ValueError, match="weight: must be finite and non-negative"):
        prob.add(limit, d=u.dofs, lo=-1.0, hi=1.0, weight=-1.0)
    with pytest.raises(ValueError, match=r"argument 'weight': shape \(3,\) does not fit; allowed shapes: \(4,\)"):
        prob.add(br.damping(u, weight=br.per_instance(np.ones(3, np.float32))))
    with pytest.raises(ValueError, match=r"allowed shapes: \(\) or \(3,\) or \(3, 3\) or \(4, 3, 3\)"):
        prob.add(br.damping(u, weight=np.ones(5, np.float32)))
    prob.add(br.damping(u, weight=br.per_instance(np.ones(4, np.float32))))
    prob.add(limit, d=u.dofs, lo=-1.0, hi=1.0, weight=np.ones((3, 3), np.float32))
    assert len(prob.terms) == 2


def test_instances_must_agree(chain):
    robot, u, x, prob = chain
    prob.add(br.damping(u))
    other = br.tangents(robot, instances=8, frames=3, name="v")
    with pytest.raises(ValueError, match=r"term 'damping#2': argument 'blocks' \(v\[base, arm, hand; frames 0:3\]\) has 8 instances but the problem has 4"):
        prob.add(br.damping(other))


def test_residual_declarations():
    with pytest.raises(TypeError, match="parameter 'b' has no annotation"):
        @br.residual
        def bad(b) -> float:
            return 0.0
    with pytest.raises(TypeError, match="annotate its return as float or a Warp float vector"):
        @br.residual
        def bad2(d: br.Dof):
            return d.value
    with pytest.raises(TypeError, match="needs at least one sample parameter"):
        @br.residual
        def bad3(a: float) -> float:
            return a
    with pytest.raises(TypeError, match=r"limit.jacobian: parameters \['d', 'lo'\] must equal the residual's \['d', 'lo', 'hi'\]"):
        @limit.jacobian
        def rows(d, lo):
            return 1.0
    with pytest.raises(TypeError, match="is evaluated inside generated kernels"):
        limit(None, 0.0, 1.0)


def test_orders_are_checked(chain):
    robot, u, x, prob = chain
    prob.add(reach, b=x["hand"], target=np.zeros(3, np.float32), offset=(0.0, 0.0, 0.0))
    prob.add(br.damping(u))
    o = br.blocks(2, instances=4, frames=3, name="o2")
    with pytest.raises(ValueError, match="block set 'o2' is not in this problem"):
        br.plan(prob, br.order.tree(u) + br.order.eliminate(o))
    with pytest.raises(ValueError, match=r"tree\(u\[base; frames 0:3\]\) substitutes x\[base\]@0, which tree\(u.* already substituted"):
        br.plan(prob, br.order.tree(u) + br.order.tree(u[0]))
    with pytest.raises(ValueError, match=r"eliminate\(u\[arm; frames 0:3\]\) eliminates u\[arm\]@0, which tree\(u.* already eliminated"):
        br.plan(prob, br.order.tree(u) + br.order.eliminate(u[1]))
    with pytest.raises(ValueError, match=r"does not eliminate unknowns u\[base\]@0.*add recipes that cover them"):
        br.plan(prob, br.order.tree(u[1:]))
    with pytest.raises(ValueError, match=r"substitutes x\[arm\]@0 after its parent x\[base\]@0"):
        br.plan(prob, br.order.tree(u[0]) + br.order.tree(u[1:]))
    with pytest.raises(ValueError, match="expects joint tangents"):
        br.order.tree(x)
    with pytest.raises(ValueError, match="time='backwards' is not supported"):
        br.order.frames(u, time="backwards")
    with pytest.raises(ValueError, match="are twists, which are substituted"):
        br.order.eliminate(x)
    with pytest.raises(ValueError, match="has no frame axis"):
        br.order.frames(br.tangents(robot))
    with pytest.raises(TypeError, match="order must be built with br.order"):
        br.plan(prob, "tree")
    with pytest.raises(ValueError, match="the problem has no terms"):
        br.plan(br.Problem(), br.order.tree(u))
