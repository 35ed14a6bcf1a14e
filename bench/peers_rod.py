"""Case 2 of bench/peers_gpu.py: the clamped aluminium tube (design/peers.md, table 3.1) in flexwarp and in the rod
of Newton 1.8 (newton.Rod + ModelBuilder.add_rod: capsule bodies joined by rod joints, stepped by SolverVBD).

Tube: L = 1.5 m along +x, d 30/27 mm, aluminium 6061 (E 68.9 GPa, nu 0.33, rho 2700; the data of flexwarp's
two-link links), clamped at x = 0, gravity (0, 0, -9.81) switched on at t = 0 with the tube straight and at rest:
the tip oscillates about the static deflection (2.392 mm with shear) at the first bending frequency (12.68 Hz).
Measured: max over the steps in (0, t_end] of |z_tip(t) - z_ref(t)|, relative to the static deflection, where
z_ref is flexwarp at 64 elements and h = 1e-4 on the same device (the converged reference: 32 elements differ from
it by about 0.5 % of the static deflection at 0.25 s, h = 5e-5 changes nothing); the Euler-Bernoulli modal
solution (linear beam, no shear or rotary inertia) is printed beside it as an independent check: it drifts from the
reference by ~2.5 % of the static deflection over 0.25 s, the phase of the ~0.1 % lower first frequency that shear
and rotary inertia give (Exudyn's GE beam: 12.665 Hz at N = 20 against Euler-Bernoulli's 12.677 Hz, peers.md).

Newton's rod gets the tube's rigidities directly (stretch EA, shear kGA, bend EI, twist GJ: Newton derives the
joint stiffness R / L_dual), the tube's segment mass rho A L_s and inertia (rho I L_s + m L_s^2 / 12 transverse,
2 rho I L_s axial) written over the capsules' solid-density values, and one kinematic segment behind the clamp
(x in [-L_s, 0]) so that the first rod joint sits at the clamp and all N segments over the 1.5 m are free.
"""
from __future__ import annotations

import math
import time

import numpy as np

GRAVITY = 9.81
LENGTH = 1.5


def tube():
    """Section and material of the two-link links, with the derived data the rod needs."""
    from flexwarp.scenes.two_link_arm import TwoLinkSpec
    from flexwarp.sections import Section

    spec = TwoLinkSpec(model="FF")
    mat = spec.material
    sec = Section.tube(spec.d_outer, spec.d_inner, mat.nu)
    k = np.diag(sec.stiffness(mat))  # EA, kGA, kGA, GJ, EI, EI
    m = np.diag(sec.mass(mat))  # rho A (x3), rho J, rho I, rho I
    return dict(sec=sec, mat=mat, EA=k[0], kGA=k[1], GJ=k[3], EI=k[4], rhoA=m[0], rhoJ=m[3], rhoI=m[4],
                radius=spec.d_outer / 2)


def static_tip(t=None):
    """Linear-beam static tip deflection under the tube's weight [m]: q L^4 / (8 EI) + q L^2 / (2 kGA)."""
    t = t or tube()
    q = t["rhoA"] * GRAVITY
    return q * LENGTH**4 / (8 * t["EI"]) + q * LENGTH**2 / (2 * t["kGA"])


def euler_bernoulli_tip(times, modes=8):
    """Tip deflection z(t) [m] (negative down) of the Euler-Bernoulli cantilever released from rest, straight, under
    its weight: w = w_s - sum_n c_n phi_n cos(w_n t), c_n the projection of the static shape on mode n."""
    from scipy.optimize import brentq

    t = tube()
    q, ei, rho_a, L = t["rhoA"] * GRAVITY, t["EI"], t["rhoA"], LENGTH
    x = np.linspace(0.0, L, 4001)
    ws = q * x**2 * (6 * L * L - 4 * L * x + x * x) / (24 * ei)
    tip = np.full(len(times), ws[-1])
    for n in range(modes):
        bl = brentq(lambda b: math.cos(b) * math.cosh(b) + 1, (n + 0.3) * math.pi, (n + 0.7) * math.pi)
        beta = bl / L
        sig = (math.cosh(bl) + math.cos(bl)) / (math.sinh(bl) + math.sin(bl))
        phi = np.cosh(beta * x) - np.cos(beta * x) - sig * (np.sinh(beta * x) - np.sin(beta * x))
        c = np.trapezoid(ws * phi, x) / np.trapezoid(phi * phi, x)
        tip -= c * phi[-1] * np.cos(beta * beta * math.sqrt(ei / rho_a) * np.asarray(times))
    return -tip


# ---------------------------------------------------------------------------------------------------------------
# flexwarp
def flexwarp_cantilever(elements, inertia="lumped"):
    from flexwarp.builder import SceneBuilder

    t = tube()
    b = SceneBuilder(gravity=(0.0, 0.0, -GRAVITY), inertia=inertia)
    beam = b.add_beam((0, 0, 0), (LENGTH, 0, 0), elements, t["sec"], t["mat"], name="tube")
    b.add_joint("rigid", None, beam.first, position=(0, 0, 0))
    return b, beam.last


def flexwarp_trajectory(device, elements, dt, t_end, options=None):
    """Tip z [m] after every step, one instance. Returns (times, z)."""
    from flexwarp.solver import GeneralizedAlpha, SolverOptions

    b, tip = flexwarp_cantilever(elements)
    model, state = b.finalize(batch=1, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, **(options or {})))
    sim.initialize(state)
    n = int(round(t_end / dt))
    z = np.empty(n)
    for i in range(n):
        sim.step(state)
        z[i] = state.pose.numpy()[0, tip, 2, 3]
    return dt * np.arange(1, n + 1), z


def flexwarp_rate(device, elements, dt, batch, steps, options=None):
    """(setup + warm-up s, steady s per step, note) of `steps` timed steps at `batch`."""
    import warp as wp

    from flexwarp.solver import GeneralizedAlpha, SolverOptions

    t0 = time.perf_counter()
    b, _ = flexwarp_cantilever(elements)
    model, state = b.finalize(batch=batch, device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, **(options or {})))
    sim.initialize(state)
    for _ in range(2):
        sim.step(state)
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(state)
    wp.synchronize_device(device)
    it = float(state.newton_iters.numpy().mean())
    return warm, (time.perf_counter() - t0) / steps, f"float64, Newton it {it:.2f}"


# ---------------------------------------------------------------------------------------------------------------
# Newton 1.8 rod
def newton_rod_model(newton, wp, segments, batch, device):
    t = tube()
    ls = LENGTH / segments
    rod = newton.Rod.create_straight(start=wp.vec3(-ls, 0.0, 0.0), direction=wp.vec3(1.0, 0.0, 0.0),
                                     length=LENGTH + ls, segment_count=segments + 1, radius=t["radius"],
                                     stretch_rigidity=t["EA"], shear_rigidity=t["kGA"], bend_rigidity=t["EI"],
                                     twist_rigidity=t["GJ"])
    one = newton.ModelBuilder(gravity=(0.0, 0.0, -GRAVITY))
    bodies, _ = one.add_rod(rod=rod, label="tube")
    m = t["rhoA"] * ls
    jt, ja = t["rhoI"] * ls + m * ls * ls / 12, t["rhoJ"] * ls  # body frame: local z along the rod
    for i, body in enumerate(bodies):
        if i == 0:  # the clamp: kinematic segment behind x = 0
            one.body_mass[body], one.body_inv_mass[body] = 0.0, 0.0
            one.body_inertia[body], one.body_inv_inertia[body] = wp.mat33(0.0), wp.mat33(0.0)
        else:
            one.body_mass[body], one.body_inv_mass[body] = m, 1.0 / m
            one.body_inertia[body] = wp.mat33(jt, 0.0, 0.0, 0.0, jt, 0.0, 0.0, 0.0, ja)
            one.body_inv_inertia[body] = wp.mat33(1 / jt, 0.0, 0.0, 0.0, 1 / jt, 0.0, 0.0, 0.0, 1 / ja)
    builder = newton.ModelBuilder(gravity=(0.0, 0.0, -GRAVITY))
    builder.replicate(one, batch)
    builder.color()
    return builder.finalize(device=device), len(bodies), ls


_MODELS = {}  # (segments, batch, device) -> built model: the build (replicate, colour, finalize) takes ~0.3 ms per
# world, so each is built once and shared by the iteration/step variants (SolverVBD reads the model, new states each)


def cached_rod_model(newton, wp, segments, batch, device):
    key = (segments, batch, str(device))
    if key not in _MODELS:

        _MODELS[key] = newton_rod_model(newton, wp, segments, batch, device)
    return _MODELS[key]


class NewtonRod:
    """Newton's rod of `segments` free segments (+ the clamp) in `batch` worlds, SolverVBD with `iterations`."""

    def __init__(self, device, segments, iterations, batch):
        import newton
        import warp as wp

        self.wp, self.device, self.batch = wp, device, batch
        with wp.ScopedDevice(device):
            self.model, self.nb, self.ls = cached_rod_model(newton, wp, segments, batch, device)
            self.solver = newton.solvers.SolverVBD(self.model, iterations=iterations)
            self.states = [self.model.state(), self.model.state()]
            self.control = self.model.control()

    def advance(self, k, dt):
        with self.wp.ScopedDevice(self.device):
            for _ in range(k):
                self.states[0].clear_forces()
                self.solver.step(self.states[0], self.states[1], self.control, None, dt)
                self.states[0], self.states[1] = self.states[1], self.states[0]

    def tip(self):
        """Tip positions (B, 3) [m]: the far end of each world's last capsule."""
        from peers_pendulum import _transform_point

        q = self.states[0].body_q.numpy().reshape(self.batch, self.nb, 7).astype(np.float64)
        return _transform_point(q[:, -1], (0.0, 0.0, self.ls / 2))


def newton_trajectory(device, segments, iterations, dt, t_end):
    rod = NewtonRod(device, segments, iterations, 1)
    n = int(round(t_end / dt))
    z = np.empty(n)
    for i in range(n):
        rod.advance(1, dt)
        z[i] = rod.tip()[0, 2]
    return dt * np.arange(1, n + 1), z


def newton_rate(device, segments, iterations, dt, batch, steps, graph_steps=10):
    """(setup + warm-up s, steady s per step, note); CUDA graph of graph_steps steps on a CUDA device."""
    wp = __import__("warp")
    t0 = time.perf_counter()
    rod = NewtonRod(device, segments, iterations, batch)
    rod.advance(2, dt)
    graph = None
    if wp.get_device(device).is_cuda:
        with wp.ScopedDevice(device), wp.ScopedCapture() as cap:
            rod.advance(graph_steps + graph_steps % 2, dt)
        graph = cap.graph
        wp.capture_launch(graph)
    wp.synchronize_device(device)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    k = graph_steps + graph_steps % 2
    reps = max(1, steps // k) if graph else steps
    for _ in range(reps):
        if graph:
            wp.capture_launch(graph)
        else:
            rod.advance(1, dt)
    wp.synchronize_device(device)
    timed = reps * k if graph else reps
    return warm, (time.perf_counter() - t0) / timed, f"float32, VBD {iterations} it, graph {k if graph else 0}"


def max_error(times, z, ref_times, ref_z):
    """max |z - z_ref| over the steps of z, z_ref interpolated linearly (reference step divides every step)."""
    return float(np.max(np.abs(z - np.interp(times, ref_times, ref_z))))
