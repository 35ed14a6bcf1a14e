"""The block path of the step Jacobians (flexwarp/derivatives/structured.py: J_w and E kept in the block storage,
the structured elimination and its transpose, the joints' cross blocks by Woodbury) against the dense reference
path of the same step (docs/derivatives.md Sec. 5): matrices, products, solves, and whole gradients."""
import numpy as np
import pytest
from derivative_cases import TIGHT, arm, crank_targets, four_bar, rel_err, tendon_arm

from flexwarp.derivatives import NodePoint, Param, Rollout, TrackingCost, sensitivities, vjp
from flexwarp.derivatives.structured import BlockAlgebra
from flexwarp.solver.elimination import elimination_plan

PARAMS = [Param.scale("elem_stiffness"), Param.scale("node_mass"), Param.scale("joint_damping")]


def case(scene, device):
    if scene == "arm":
        b, hd = arm(elements=3)
        outputs, forces, targets, u = [NodePoint(hd.tip_node)], "all", None, None
    elif scene == "four_bar":
        b, cp = four_bar()
        outputs, forces, targets, u = [NodePoint(cp.last)], None, "all", crank_targets(1, 5)
    else:
        b, beam = tendon_arm()
        outputs, forces, targets, u = [NodePoint(beam.last)], None, None, None
    model, state = b.finalize(device=device)
    ro = Rollout(model, TIGHT, outputs, params=PARAMS, forces=forces, targets=targets)
    return ro, state, u


def dense_and_block(ro, rec):
    ro.jac.set_structured(False)
    dense = ro.jac.at(rec)
    ro.jac.set_structured(True)
    return dense, ro.jac.at(rec)


@pytest.mark.parametrize("scene", ["arm", "four_bar", "tendon_arm"])
def test_block_step_equals_dense_step(scene, device):
    """J_w, E, E^T, and the solves with J_w and J_w^T (several right-hand sides) of the block path equal the
    dense path's (1e-10 relative); the arm and the four-bar have cross blocks (joints between two nodes)."""
    ro, state, u = case(scene, device)
    assert ro.jac.structured and ro.jac.dev_ops is not None
    _, tape = ro.run(state, u, steps=5)
    d, s = dense_and_block(ro, tape.records[-1])
    assert rel_err(s.jw, d.jw) < 1e-12
    m = ro.model
    rng = np.random.default_rng(0)
    x = rng.standard_normal((m.batch, 4 * m.nq, 3))
    nu = rng.standard_normal((m.batch, m.n, 3))
    assert rel_err(s.apply_e(x), d.apply_e(x)) < 1e-12
    assert rel_err(s.apply_e_t(nu), d.apply_e_t(nu)) < 1e-12
    assert rel_err(s.solve(nu), d.solve(nu)) < 1e-10
    assert rel_err(s.solve_t(nu), d.solve_t(nu)) < 1e-10
    if scene != "tendon_arm":  # joints between two nodes: their K_g blocks are virtual elements' offd blocks
        assert len(ro.jac._elem_node) > ro.model.n_elem


def test_woodbury_cross_blocks_equal_dense(device):
    """Where virtual elements would close a cycle the cross blocks stay apart (Woodbury): forced here on the
    four-bar, the block solves still equal the dense ones."""
    ro, state, u = case("four_bar", device)
    _, tape = ro.run(state, u, steps=4)
    d, _ = dense_and_block(ro, tape.records[-1])
    jac, m = ro.jac, ro.model
    jac._elem_node = m.elem_node.numpy()[: m.n_elem]
    jac._slots = {k: v for k, v in jac._slots.items() if v < 2 * m.n_elem}
    jac.alg = BlockAlgebra(jac._elem_node, elimination_plan(m), m.n_node, jac.alg.nz, m.n_jcoord)
    jac.dev_ops = None  # the host path (NumPy) is the one with cross blocks
    s = jac.at(tape.records[-1])
    assert s.ops.cross
    nu = np.random.default_rng(1).standard_normal((m.batch, m.n, 2))
    assert rel_err(s.jw, d.jw) < 1e-12
    assert rel_err(s.solve(nu), d.solve(nu)) < 1e-10
    assert rel_err(s.solve_t(nu), d.solve_t(nu)) < 1e-10


def test_block_gradients_equal_dense_gradients(device):
    """Whole adjoint gradient and forward sensitivities of the arm: block path = dense path (1e-10)."""
    ro, state, _ = case("arm", device)
    cost = TrackingCost(np.array([0.5, 0.5, 0.0]))
    out = {}
    for on in (False, True):
        ro.jac.set_structured(on)
        y, tape = ro.run(state, steps=6)
        gu, gth, _ = vjp(ro, tape, cost(y)[1])
        _, dy, _ = sensitivities(ro, state, steps=6)
        out[on] = (gu, gth, dy)
    for a, b in zip(out[True], out[False]):
        assert rel_err(a, b) < 1e-10
