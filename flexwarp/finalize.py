"""Batched Model and State from scene builders: finalize_batch (one builder per instance, or one replicated) and
make_state (zeroed State arrays for a Model). SceneBuilder.finalize calls finalize_batch."""
from __future__ import annotations

import numpy as np
import warp as wp

from flexwarp import actuation, contact
from flexwarp.errors import InputError
from flexwarp.model import WARP_DTYPES, Model, State


def finalize_batch(builders, device: str = "cpu", batch: int | None = None):
    """Model and State from one builder per instance (same topology; parameters may differ). With a single
    builder and `batch`, the instance is replicated."""
    if not builders:
        raise InputError("finalize_batch needs at least one builder")
    topo = builders[0].topology()
    for i, b in enumerate(builders[1:], 1):
        if b.topology() != topo:
            raise InputError(f"builder {i} has a different topology (nodes, elements, joints, drives) from builder 0")
    nb = batch if batch is not None else len(builders)
    if len(builders) not in (1, nb):
        raise InputError(f"got {len(builders)} builders for batch {nb}")
    # ---- issue 17: sizes checked before memory is taken (flexwarp.io.budget) ----
    from flexwarp.io import budget

    counts = budget.Counts(topo["n_node"], topo["n_elem"], topo["n_joint"], topo["n_jcoord"])
    budget.check_model(counts, nb, device, f"the model ({counts.text()})")
    # ---- end issue 17 ----
    params = [b.instance_arrays() for b in builders]
    arrays = {}
    for name, dtype in WARP_DTYPES.items():
        vals = [p[name] for p in params]
        a = vals[0] if all(np.array_equal(vals[0], v) for v in vals[1:]) else np.concatenate(vals, axis=0)
        arrays[name] = wp.array(a, dtype=dtype, device=device)

    def iarr(x, shape=None):
        x = np.asarray(x, dtype=np.int32)
        if x.size == 0:
            x = np.zeros(shape or (1,), dtype=np.int32)
        return wp.array(x, dtype=int, device=device)

    model = Model(
        batch=nb, n_node=topo["n_node"], n_elem=topo["n_elem"], n_joint=topo["n_joint"], n_jcoord=topo["n_jcoord"],
        inertia=topo["inertia"], gravity=np.array(topo["gravity"]), device=device,
        elem_node=iarr(topo["elem_node"], (1, 2)) if topo["n_elem"] else wp.zeros((1, 2), dtype=int, device=device),
        joint_type=iarr(topo["joint_type"]), joint_parent=iarr(topo["joint_parent"]),
        joint_child=iarr(topo["joint_child"]),
        joint_ncoord=iarr(topo["joint_ncoord"]), joint_coord_adr=iarr(topo["joint_coord_adr"]),
        joint_drive=iarr(topo["joint_drive"]),
        names=dict(nodes=builders[0].node_names, joints=[j.name for j in builders[0].joints]),
        **arrays,
    )
    model.contact = contact.build_contact_model(builders, nb, device)  # None without contact pairs (issue 13)
    states = [b.initial_state_arrays() for b in builders]
    if len(states) == 1:
        states = states * nb
    st = {k: np.stack([s[k] for s in states]) for k in states[0]}
    state = make_state(model, device)
    state.pose.assign(wp.array(st["pose"], dtype=wp.mat44d, device=device))
    state.q.assign(wp.array(st["q"], dtype=wp.float64, device=device))
    state.v.assign(wp.array(st["v"], dtype=wp.float64, device=device))
    state.drive_target.assign(wp.array(st["drive_target"], dtype=wp.vec3d, device=device))
    actuation.attach_model(model, builders, device)  # tendons and rest strain (issue 13)
    state.tendon_tension, state.strain_input, state.moment_input = (
        wp.array(x, dtype=wp.float64, device=device) for x in actuation.initial_inputs(builders, nb))
    return model, state


def make_state(model: Model, device: str | None = None) -> State:
    dev = device or model.device
    b = model.batch
    z = lambda *shape: wp.zeros(shape, dtype=wp.float64, device=dev)  # noqa: E731
    return State(
        pose=wp.zeros((b, model.n_node), dtype=wp.mat44d, device=dev),
        q=z(b, max(model.n_jcoord, 1)), v=z(b, model.nq), vdot=z(b, model.nq), a=z(b, model.nq),
        lam=z(b, max(model.nc, 1)), time=z(b),
        status=wp.zeros(b, dtype=int, device=dev), frozen=wp.zeros(b, dtype=int, device=dev),
        fail_time=wp.array(np.full(b, np.nan), dtype=wp.float64, device=dev),
        newton_iters=wp.zeros(b, dtype=int, device=dev),
        joint_force=z(b, max(model.n_jcoord, 1)),
        drive_target=wp.zeros((b, max(3 * model.n_joint, 1)), dtype=wp.vec3d, device=dev),
        load_factor=wp.array(np.ones(b), dtype=wp.float64, device=dev),
        tendon_tension=z(b, max(model.n_tendon, 1)), strain_input=z(b, max(model.n_strain_input, 1)),
        moment_input=z(b, max(model.n_moment_input, 1)),
    )
