"""Case 1 of bench/peers_gpu.py: the rigid double pendulum made of flexwarp's two RR links, in flexwarp, Newton 1.8
(Featherstone, XPBD) and MuJoCo Warp, against a scipy solve of its ODE.

The bodies are the RR links of flexwarp.scenes.two_link (bench/bench_step.py's 'RR'): two aluminium tubes
(d 30/27 mm, 1.5 m, rho 2700) along +x, each a rigid body at its centre with flexwarp.scenes.two_link_arm's
rigid_tube_link mass and inertia; joint 1 (ground - link 1, at the origin) and joint 2 (link 1 - link 2, at x = 1.5)
revolute about z. The RR scene drives joint 1 (rest-to-rest) with gravity along -z, perpendicular to the motion, so
that gravity does no work; a drive has no counterpart in Newton's solvers. Here both joints are passive and gravity
is (0, -9.81, 0) in the plane of motion: the links start straight along +x at rest and fall (a double pendulum
released from horizontal). The reference is the pendulum's ODE (Lagrange, absolute link angles) solved by scipy's
DOP853 at rtol 1e-12; the error is |tip - tip_ref| at t_end (tip = far end of link 2).
"""
from __future__ import annotations

import math
import time

import numpy as np

GRAVITY = 9.81


def link_data():
    """Mass [kg], principal inertia about the centre (axial, transverse, transverse) [kg m^2] and length [m] of one
    RR link: the formulas of flexwarp.scenes.two_link_arm.rigid_tube_link (the numbers the RR model uses)."""
    from flexwarp.scenes.two_link_arm import TwoLinkSpec
    from flexwarp.sections import Section

    spec = TwoLinkSpec(model="RR")
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    m = spec.material.rho * sec.A * spec.length1
    rsq = 2 * (sec.I2 + sec.I3) / sec.A
    jxx, jyy = m * rsq / 2, m * (3 * rsq + spec.length1**2) / 12
    assert spec.length1 == spec.length2
    return m, (jxx, jyy, jyy), spec.length1


# ---------------------------------------------------------------------------------------------------------------
# reference: the ODE of the compound double pendulum (absolute angles a, b of links 1 and 2 from +x)
def reference_tip(t_end: float) -> np.ndarray:
    """Tip (x, y, 0) [m] at t_end from scipy's DOP853 (rtol 1e-12, atol 1e-12)."""
    from scipy.integrate import solve_ivp

    m, (_, izz, _), L = link_data()
    c = m * L * L / 2

    def rhs(_t, y):
        a, b, da, db = y
        mass = np.array([[m * L * L / 4 + izz + m * L * L, c * math.cos(a - b)],
                         [c * math.cos(a - b), m * L * L / 4 + izz]])
        f = -np.array([c * math.sin(a - b) * db * db + 1.5 * m * GRAVITY * L * math.cos(a),
                       -c * math.sin(a - b) * da * da + 0.5 * m * GRAVITY * L * math.cos(b)])
        return [da, db, *np.linalg.solve(mass, f)]

    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12)
    a, b = sol.y[0, -1], sol.y[1, -1]
    return np.array([L * (math.cos(a) + math.cos(b)), L * (math.sin(a) + math.sin(b)), 0.0])


# ---------------------------------------------------------------------------------------------------------------
# flexwarp
def flexwarp_builder():
    """The two RR links, both joints passive, gravity in the plane."""
    from flexwarp.builder import SceneBuilder
    from flexwarp.scenes.two_link_arm import TwoLinkSpec, rigid_tube_link
    from flexwarp.sections import Section

    spec = TwoLinkSpec(model="RR")
    sec = Section.tube(spec.d_outer, spec.d_inner, spec.material.nu)
    b = SceneBuilder(gravity=(0.0, -GRAVITY, 0.0))
    l1 = rigid_tube_link(b, 0.0, spec.length1, sec, spec.material, "link1")
    l2 = rigid_tube_link(b, spec.length1, spec.length2, sec, spec.material, "link2")
    b.add_joint("revolute", None, l1, position=(0, 0, 0), axis=(0, 0, 1), name="joint1")
    b.add_joint("revolute", l1, l2, position=(spec.length1, 0, 0), axis=(0, 0, 1), name="joint2")
    return b, l2, np.array([spec.length2 / 2, 0.0, 0.0])


def run_flexwarp(device, batch, dt, n_steps, options=None):
    """Steps the pendulum n_steps; returns (warm-up s, steady s per step, tip (B, 3), Newton iterations)."""
    import warp as wp

    from flexwarp.solver import SolverOptions
    from flexwarp.solver.rigid_tree import make_solver

    t0 = time.perf_counter()
    b, tip_node, tip_off = flexwarp_builder()
    model, state = b.finalize(batch=batch, device=device)
    sim = make_solver(model, SolverOptions(dt=dt, **(options or {})))
    warm_n = min(2, n_steps)
    sim.initialize(state)
    for _ in range(warm_n):
        sim.step(state)
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(n_steps - warm_n):
        sim.step(state)
    wp.synchronize_device(device)
    steady = (time.perf_counter() - t0) / (n_steps - warm_n) if n_steps > warm_n else float("nan")
    pose = state.pose.numpy()[:, tip_node]
    tip = pose[:, :3, 3] + pose[:, :3, :3] @ tip_off
    ok = int((state.status.numpy() == 0).sum())
    return dict(warm=warm, step_s=steady, tip=tip, note=f"Newton it {float(state.newton_iters.numpy().mean()):.2f}, "
                f"ok {ok}/{batch}")


# ---------------------------------------------------------------------------------------------------------------
# Newton 1.8
def newton_model(newton, wp, batch, device):
    """One world per instance (ModelBuilder.replicate); body origins at the link centres."""
    m, (jxx, jyy, jzz), L = link_data()
    one = newton.ModelBuilder(gravity=(0.0, -GRAVITY, 0.0))
    inertia = wp.mat33(jxx, 0.0, 0.0, 0.0, jyy, 0.0, 0.0, 0.0, jzz)
    links = [one.add_link(xform=wp.transform(wp.vec3(L / 2 + i * L, 0.0, 0.0), wp.quat_identity()), mass=m,
                          inertia=inertia, lock_inertia=True, label=f"link{i + 1}") for i in range(2)]
    half = wp.transform(wp.vec3(L / 2, 0.0, 0.0), wp.quat_identity())
    back = wp.transform(wp.vec3(-L / 2, 0.0, 0.0), wp.quat_identity())
    j0 = one.add_joint_revolute(parent=-1, child=links[0], axis=wp.vec3(0.0, 0.0, 1.0),
                                parent_xform=wp.transform_identity(), child_xform=back)
    j1 = one.add_joint_revolute(parent=links[0], child=links[1], axis=wp.vec3(0.0, 0.0, 1.0), parent_xform=half,
                                child_xform=back)
    one.add_articulation([j0, j1], label="pendulum")
    builder = newton.ModelBuilder(gravity=(0.0, -GRAVITY, 0.0))
    builder.replicate(one, batch)
    return builder.finalize(device=device), L


_MODELS = {}  # (batch, device) -> model, shared by the solvers and steps (they read it; each run has new states)


def cached_newton_model(newton, wp, batch, device):
    key = (batch, str(device))
    if key not in _MODELS:

        _MODELS[key] = newton_model(newton, wp, batch, device)
    return _MODELS[key]


def run_newton(solver_name, device, batch, dt, n_steps, graph_steps=10):
    """Newton 1.8 with SolverFeatherstone (angular damping 0) or SolverXPBD (defaults); no contacts. CUDA graphs of
    graph_steps steps on a CUDA device. Returns what run_flexwarp returns."""
    import newton
    import warp as wp

    t0 = time.perf_counter()
    with wp.ScopedDevice(device):
        model, L = cached_newton_model(newton, wp, batch, device)
        if solver_name == "featherstone":
            solver = newton.solvers.SolverFeatherstone(model, angular_damping=0.0)
        else:
            solver = newton.solvers.SolverXPBD(model)
        s0, s1, control = model.state(), model.state(), model.control()
        newton.eval_fk(model, model.joint_q, model.joint_qd, s0)
        states = [s0, s1]

        def advance(k):
            for _ in range(k):
                states[0].clear_forces()
                solver.step(states[0], states[1], control, None, dt)
                states[0], states[1] = states[1], states[0]

        use_graph = wp.get_device(device).is_cuda and n_steps > 2 * graph_steps
        graph_steps = graph_steps + graph_steps % 2  # even: the buffers swap back
        advance(2)
        done = 2
        graph = None
        if use_graph:
            with wp.ScopedCapture() as cap:
                advance(graph_steps)
            graph = cap.graph
            wp.capture_launch(graph)
            done += graph_steps
        wp.synchronize_device(device)
        warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        timed = 0
        while done + (graph_steps if graph else 1) <= n_steps:
            if graph:
                wp.capture_launch(graph)
                done, timed = done + graph_steps, timed + graph_steps
            else:
                advance(1)
                done, timed = done + 1, timed + 1
        wp.synchronize_device(device)
        steady = (time.perf_counter() - t0) / timed if timed else float("nan")
        advance(n_steps - done)
        wp.synchronize_device(device)
        q = states[0].body_q.numpy().reshape(batch, 2, 7).astype(np.float64)
    tip = _transform_point(q[:, 1], (L / 2, 0.0, 0.0))
    return dict(warm=warm, step_s=steady, tip=tip, note=f"float32, graph {graph_steps if graph else 0} steps")


def _transform_point(xform7, p):
    """Warp transforms (..., 7) = (px, py, pz, qx, qy, qz, qw) applied to the point p: (..., 3)."""
    xform7 = np.asarray(xform7, dtype=np.float64)
    x, y, z, w = (xform7[..., i] for i in range(3, 7))
    px, py, pz = p
    return xform7[..., :3] + np.stack([
        (1 - 2 * (y * y + z * z)) * px + 2 * (x * y - z * w) * py + 2 * (x * z + y * w) * pz,
        2 * (x * y + z * w) * px + (1 - 2 * (x * x + z * z)) * py + 2 * (y * z - x * w) * pz,
        2 * (x * z - y * w) * px + 2 * (y * z + x * w) * py + (1 - 2 * (x * x + y * y)) * pz], axis=-1)


# ---------------------------------------------------------------------------------------------------------------
# MuJoCo Warp (skipped where mujoco / mujoco_warp do not import)
def mjcf(dt):
    """The same pendulum as MJCF: hinge joints about z, gravity -y, RK4 (MuJoCo's most accurate integrator)."""
    m, (jxx, jyy, jzz), L = link_data()
    body = (f'<inertial pos="{L / 2} 0 0" mass="{m!r}" diaginertia="{jxx!r} {jyy!r} {jzz!r}"/>'
            f'<geom type="capsule" fromto="0 0 0 {L} 0 0" size="0.015" contype="0" conaffinity="0"/>')
    return (f'<mujoco model="double_pendulum"><option timestep="{dt!r}" gravity="0 -{GRAVITY} 0" integrator="RK4">'
            '<flag contact="disable"/></option><worldbody>'
            f'<body name="link1" pos="0 0 0"><joint type="hinge" axis="0 0 1"/>{body}'
            f'<body name="link2" pos="{L} 0 0"><joint type="hinge" axis="0 0 1"/>{body}'
            '</body></body></worldbody></mujoco>')


def run_mujoco_warp(device, batch, dt, n_steps, graph_steps=10):
    """MuJoCo Warp (mjwarp.put_model / make_data / step), nworld = batch. Returns what run_flexwarp returns."""
    import mujoco
    import mujoco_warp as mjw
    import warp as wp

    t0 = time.perf_counter()
    with wp.ScopedDevice(device):
        mjm = mujoco.MjModel.from_xml_string(mjcf(dt))
        mjd = mujoco.MjData(mjm)
        mujoco.mj_forward(mjm, mjd)
        m = mjw.put_model(mjm)
        d = mjw.make_data(mjm, nworld=batch)
        use_graph = wp.get_device(device).is_cuda and n_steps > 2 * graph_steps
        mjw.step(m, d)
        done, graph = 1, None
        if use_graph:
            with wp.ScopedCapture() as cap:
                for _ in range(graph_steps):
                    mjw.step(m, d)
            graph = cap.graph
            wp.capture_launch(graph)
            done += graph_steps
        wp.synchronize_device(device)
        warm = time.perf_counter() - t0
        t0, timed = time.perf_counter(), 0
        while done + (graph_steps if graph else 1) <= n_steps:
            if graph:
                wp.capture_launch(graph)
            else:
                mjw.step(m, d)
            k = graph_steps if graph else 1
            done, timed = done + k, timed + k
        wp.synchronize_device(device)
        steady = (time.perf_counter() - t0) / timed if timed else float("nan")
        for _ in range(n_steps - done):
            mjw.step(m, d)
        q = d.qpos.numpy().astype(np.float64)  # hinge angles; site_xpos would lag one step
    _, _, L = link_data()
    a, b = q[:, 0], q[:, 0] + q[:, 1]
    tip = np.stack([L * (np.cos(a) + np.cos(b)), L * (np.sin(a) + np.sin(b)), np.zeros(batch)], axis=1)
    return dict(warm=warm, step_s=steady, tip=tip, note=f"float32, RK4, graph {graph_steps if graph else 0} steps")
