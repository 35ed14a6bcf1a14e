"""Vibration-free move of the seed arm (issue 15 item 2; docs/vibration_free_move.md).

The FF arm of formulation Sec. 7 (both links flexible, gravity -z, vertical joint axes) turns joint 1 by 2 pi in
the seed's move time T = 2 pi s, starting from its static equilibrium under gravity (solve_static, elbow held).
Joint 1 is driven by kind "target" (the per-step position is the rollout's input, so the adjoint differentiates
it; its torque is the drive multiplier, tau_1 = -lam[6 j1 + 5] as in studies/sweep). Two variants:

  (a) "locked": joint 2 is a rigid joint (the scene API's fixed joint: no coordinate, no drive needed);
  (b) "passive": joint 2 is a free revolute joint, as in the seed.

Methods: the seed's q1 = t - sin t; ZV / ZVD input shapers from the first in-plane modes that flexwarp.modes
computes at the final pose (the start pose: one full turn), convolved with a rest-to-rest base shortened by the
shaper's duration (same total move time); and the move optimised by L-BFGS-B through the adjoint gradient
(flexwarp.control.move_optimization: q1 = base + sum c_k sin^2(pi t/T) sin(k pi t/T), rate and acceleration
limits as penalties). Everything is scored over the `post` seconds after the move.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexwarp.builder import Drive, SceneBuilder
from flexwarp.control.move_optimization import MoveBasis, MoveLimits, optimize_move
from flexwarp.control.shapers import shape, zv, zvd
from flexwarp.derivatives import NodePoint, Param, Rollout, Velocity, vjp
from flexwarp.errors import InputError
from flexwarp.scenes.two_link_arm import TwoLinkSpec
from flexwarp.sections import Section
from flexwarp.solver import SolverOptions, solve_static

ELBOWS = ("locked", "passive")
SETTLE_BAND = 1e-3  # [m]: "settled" = tip deflection within 1 mm of its rest value (also reported: 10 um)


@dataclass
class MoveSettings:
    """Model and optimiser settings: elements per link, step [s], rho_inf, seconds scored after the move, basis
    terms, L-BFGS-B iterations per variant, joint-1 limits [rad/s, rad/s^2] and the number of in-plane modes the
    shapers cancel."""

    elements: int = 4
    dt: float = 1e-2
    rho_inf: float = 0.9
    post: float = 2.0
    n_terms: int = 10
    maxiter: int = 40
    max_rate: float = 2.5
    max_accel: float = 2.0
    shaper_modes: int = 2
    tip_weight: float = 1.0  # variant (b): weight of the tip's variance [1/s^2] against the elbow rate squared
    robust_stiffness: float = 0.0  # > 0: optimise one command for the models at stiffness x (1, 1 + r, 1 - r)
    robust_mass: float = 0.0  # ... and node masses x (1, 1 + r, 1 - r) (with robust_stiffness, paired)

    def __post_init__(self):
        if not (isinstance(self.elements, int) and self.elements >= 1):
            raise InputError(f"elements must be an integer >= 1, got {self.elements!r}")
        for name in ("dt", "post", "max_rate", "max_accel"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a finite number > 0, got {v!r}")


SPEC = TwoLinkSpec()
AMPLITUDE = SPEC.drive_amplitude  # one full turn [rad]
MOVE_TIME = SPEC.drive_duration  # the seed's move time [s]


class MoveArm:
    """The arm of the module docstring for one elbow variant, batch instances, in static equilibrium. theta
    (batch, 2): per-instance relative changes of the elastic stiffness and the node masses (Param.scale; the
    robust design's perturbed models), None = the arm as built."""

    def __init__(self, elbow: str, settings: MoveSettings, batch: int = 1, device: str = "cpu", theta=None):
        if elbow not in ELBOWS:
            raise InputError(f"elbow must be one of {ELBOWS}, got {elbow!r}")
        s = SPEC
        sec = Section.tube(s.d_outer, s.d_inner, s.material.nu)
        b = SceneBuilder(gravity=s.gravity, inertia=s.inertia)
        l1 = b.add_beam((0, 0, 0), (s.length1, 0, 0), settings.elements, sec, s.material, name="link1")
        l2 = b.add_beam((s.length1, 0, 0), (s.length1 + s.length2, 0, 0), settings.elements, sec, s.material,
                        name="link2")
        self.joint1 = b.add_joint("revolute", None, l1.first, position=(0, 0, 0), drive=Drive.target(0.0),
                                  name="joint1")
        kind = "rigid" if elbow == "locked" else "revolute"
        self.joint2 = b.add_joint(kind, l1.last, l2.first, position=(s.length1, 0, 0), name="joint2")
        self.elbow, self.settings, self.tip_node = elbow, settings, l2.last
        self.model, self.state = b.finalize(batch=batch, device=device)
        self.options = SolverOptions(dt=settings.dt, rho_inf=settings.rho_inf, atol=1e-12, rtol=1e-12, max_iter=40)
        outputs = [NodePoint(self.tip_node)]
        if elbow == "passive":
            outputs.append(Velocity(6 * self.model.n_node))  # the elbow's rate (the only passive coordinate)
        self.rollout = Rollout(self.model, self.options, outputs, forces=None, targets="all",
                               params=[Param.scale("elem_stiffness"), Param.scale("node_mass")])
        self.theta = np.zeros((batch, 2)) if theta is None else np.asarray(theta, float).reshape(batch, 2)
        self.rollout.pset.set(self.theta)
        solve_static(self.rollout.model, self.state, load_steps=2, hold="passive")
        self.tip0 = self.state.pose.numpy()[:, self.tip_node, :3, 3].copy()  # (B, 3)

    @property
    def times(self) -> np.ndarray:
        """t_n after each step n = 1..N [s]: the move and the scored window."""
        h = self.settings.dt
        return h * np.arange(1, int(round((MOVE_TIME + self.settings.post) / h)) + 1)

    def run(self, q1: np.ndarray):
        """Rolls out joint-1 positions q1 (B, N) at self.times; returns (y (B, N, m), tape)."""
        return self.rollout.run(self.state, np.asarray(q1, float)[:, :, None], self.theta)

    def series(self, q1: np.ndarray) -> dict:
        """Time series of a run: t, q1, tip (B, N, 3), rigid tip, elbow angle and rate, joint-1 torque."""
        y, tape = self.run(q1)
        recs = tape.records
        nn = self.model.n_node
        ls = (SPEC.length1, SPEC.length2)
        if self.elbow == "passive":
            q2 = np.stack([r["q"][:, 0] for r in recs], axis=1)
            rate = np.stack([r["v"][:, 6 * nn] for r in recs], axis=1)
        else:
            q2, rate = np.zeros_like(q1), np.zeros_like(q1)
        rigid = np.zeros(q1.shape + (3,))
        rigid[..., 0] = ls[0] * np.cos(q1) + ls[1] * np.cos(q1 + q2)
        rigid[..., 1] = ls[0] * np.sin(q1) + ls[1] * np.sin(q1 + q2)
        torque = -np.stack([r["lam"][:, 6 * self.joint1 + 5] for r in recs], axis=1)
        nodes = np.stack([r["pose"][:, :, :3, 3] for r in recs], axis=1)
        return dict(t=self.times, q1=q1, tip=y[..., :3], rigid=rigid, deflection=y[..., :3] - rigid, elbow=q2,
                    elbow_rate=rate, torque=torque, nodes=nodes)


def series_metrics(s: dict, i: int, elbow: str) -> dict:
    """Scores of instance i over the window after the move (module docstring; docs/vibration_free_move.md)."""
    post = s["t"] > MOVE_TIME + 1e-9
    d = s["deflection"][i, post]
    tip = s["tip"][i, post]
    out = dict(residual_m=float(np.max(d.max(axis=0) - d.min(axis=0))),
               tip_motion_m=float(np.max(tip.max(axis=0) - tip.min(axis=0))),
               peak_torque_nm=float(np.abs(s["torque"][i]).max()),
               peak_rate=float(np.abs(np.gradient(s["q1"][i], s["t"])).max()))
    # settling: |deflection - its rest value| within the band from then on (time from the start of the move)
    ref = d[-int(max(1, d.shape[0] // 4)):].mean(axis=0) if elbow == "passive" else s["rest_deflection"]
    err = np.linalg.norm(s["deflection"][i] - ref, axis=1)
    out["settle_time_s"] = settle_time(s["t"], err)
    out["settle_time_10um_s"] = settle_time(s["t"], err, 1e-5)
    if elbow == "passive":
        r = s["elbow_rate"][i, post]
        out.update(elbow_rate=float(np.sqrt(np.mean(r * r))), elbow_rate_max=float(np.abs(r).max()))
    return out


def settle_time(t, err, band=SETTLE_BAND):
    """First time t from which err stays within band until the end of the series; None if it is still outside the
    band in the series' last 10 % (not settled within the scored window)."""
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] >= 0.9 * (err.size - 1):
        return None
    return float(t[outside[-1] + 1])


def in_plane_modes(model, state, count: int, min_hz: float = 0.5):
    """Frequencies [Hz] of the first `count` flexible in-plane (xy) modes of instance 0 at its pose
    (flexwarp.modes; drives held), and the Modes. In-plane: more node motion along y / about z than along z /
    about y; below min_hz: the passive elbow's near-rigid swing, which no shaper of a 2 pi s move can cancel."""
    from flexwarp.derivatives.modes import modes

    md = modes(model, state, count=4 * count + 4)
    shapes = md.node_shapes(model.n_node)[0]  # (k, nn, 6)
    freqs = []
    for f, sh in zip(md.frequencies[0], shapes):
        if np.isfinite(f) and f > min_hz and np.sum(sh[:, 1] ** 2 + sh[:, 5] ** 2) > np.sum(sh[:, 2] ** 2 +
                                                                                            sh[:, 4] ** 2):
            freqs.append(float(f))
    return freqs[:count], md


def shaped_profiles(freqs):
    """q1(t) of the ZV and ZVD moves (same total time T; callables of t): the rest-to-rest base of duration
    T - shaper duration convolved with the shaper of every listed mode (multi-mode shaper = product of the
    single-mode ones); also the shapers (keys "zv_shaper", "zvd_shaper")."""
    out = {}
    for name, design in (("zv", zv), ("zvd", zvd)):
        sh = design(freqs[0])
        for f in freqs[1:]:
            sh = sh.then(design(f))
        base = MoveBasis(AMPLITUDE, MOVE_TIME - sh.duration, 0)
        out[name] = lambda t, b=base, sh=sh: shape(lambda tau: b.base(tau)[0], sh, t)
        out[name + "_shaper"] = sh
    return out


def move_objective(arm: MoveArm, basis: MoveBasis):
    """objective(c) -> (J, dJ/dc) of the optimised move: mean over the scored window of |tip - tip_rest|^2 [m^2]
    (locked) or of elbow_rate^2 + tip_weight |tip - mean tip|^2 (passive); the gradient by one adjoint pass."""
    t = arm.times
    post = t > MOVE_TIME + 1e-9
    npost = int(post.sum())
    fq = basis.functions(t)[0]  # dq1_n / dc, (N, n_terms)
    w = arm.settings.tip_weight

    def objective(c):
        q1 = np.repeat(basis.evaluate(c, t)[0][None, :], arm.model.batch, axis=0)  # one command, every model
        y, tape = arm.run(q1)
        gy = np.zeros_like(y)
        if arm.elbow == "locked":
            d = y[:, post, :3] - arm.tip0[:, None, :]
            j = np.sum(d * d) / npost
            gy[:, post, :3] = 2 * d / npost
        else:
            d = y[:, post, :3] - y[:, post, :3].mean(axis=1, keepdims=True)  # the mean's gradient terms sum to 0
            r = y[:, post, 3]
            j = (np.sum(r * r) + w * np.sum(d * d)) / npost
            gy[:, post, :3] = 2 * w * d / npost
            gy[:, post, 3] = 2 * r / npost
        du, _, _ = vjp(arm.rollout, tape, gy)
        return float(j), fq.T @ du[:, :, 0].sum(axis=0)

    return objective


def optimize_variant(elbow: str, settings: MoveSettings, device="cpu"):
    """Optimised q1 coefficients of one variant: (basis, OptimizationResult, limits)."""
    rk, rm = settings.robust_stiffness, settings.robust_mass
    theta = np.array([(0.0, 0.0)] + ([(rk, rm), (-rk, -rm)] if (rk or rm) else []))
    arm = MoveArm(elbow, settings, theta.shape[0], device, theta)
    basis = MoveBasis(AMPLITUDE, MOVE_TIME, settings.n_terms)
    limits = MoveLimits(settings.max_rate, settings.max_accel)
    res = optimize_move(move_objective(arm, basis), basis, limits, maxiter=settings.maxiter)
    return basis, res, limits


METHODS = ("open_loop", "zv", "zvd", "optimized")


def variant_commands(elbow: str, settings: MoveSettings, device="cpu", log=print):
    """q1(t) of every method (callables of t [s]) and what designed them: (commands, info)."""
    arm = MoveArm(elbow, settings, 1, device)
    freqs, md = in_plane_modes(arm.model, arm.state, settings.shaper_modes)
    log(f"{elbow}: in-plane modes for the shapers {', '.join(f'{f:.4g}' for f in freqs)} Hz")
    shaped = shaped_profiles(freqs)
    basis, res, limits = optimize_variant(elbow, settings, device)
    log(f"{elbow}: optimised cost {res.cost_initial:.4g} -> {res.cost_final:.4g} in {res.iterations} iterations "
        f"({res.evaluations} gradients): {res.message}")
    seed = MoveBasis(AMPLITUDE, MOVE_TIME, 0)
    commands = {"open_loop": lambda t: seed.base(t)[0], "zv": shaped["zv"], "zvd": shaped["zvd"],
                "optimized": lambda t: basis.evaluate(res.coefficients, t)[0]}
    info = dict(frequencies=freqs, modes_table=md.table(0), shapers={k: shaped[k + "_shaper"] for k in ("zv", "zvd")},
                result=res, limits=limits, basis=basis)
    return commands, info


def evaluate_commands(elbow: str, settings: MoveSettings, commands: dict, device="cpu") -> tuple[dict, dict]:
    """All methods' commands in one batch on the arm of `settings`: (scores per method, time series)."""
    arm = MoveArm(elbow, settings, len(METHODS), device)
    t = arm.times
    s = arm.series(np.stack([commands[m](t) for m in METHODS]))
    pose0 = arm.state.pose.numpy()[0, arm.tip_node, :3, 3]
    s["rest_deflection"] = pose0 - np.array([SPEC.length1 + SPEC.length2, 0.0, 0.0])
    s["methods"] = list(METHODS)
    return {m: series_metrics(s, i, elbow) for i, m in enumerate(METHODS)}, s


def run_variant(elbow: str, settings: MoveSettings, device="cpu", log=print, check: MoveSettings | None = None):
    """Designs the commands on the arm of `settings` and scores them there (and, with `check`, on a finer arm: the
    same commands on a model they were not designed on). Returns (scores, time series, check scores or None)."""
    commands, info = variant_commands(elbow, settings, device, log)
    scores, s = evaluate_commands(elbow, settings, commands, device)
    res, basis, limits = info["result"], info["basis"], info["limits"]
    scores["optimized"].update(cost_initial=res.cost_initial, cost_final=res.cost_final, iterations=res.iterations,
                               gradients=res.evaluations, limit_ratio=list(limits.violation(basis, res.coefficients)),
                               coefficients=res.coefficients.tolist())
    for name in ("zv", "zvd"):
        scores[name]["shaper_s"] = info["shapers"][name].duration
    s.update(frequencies=info["frequencies"], modes_table=info["modes_table"])
    checked = evaluate_commands(elbow, check, commands, device)[0] if check is not None else None
    return scores, s, checked


def summary(settings: MoveSettings, device="cpu", log=print, check: MoveSettings | None = None):
    """The JSON summary of both variants (keys of issue 15) and the time series per variant."""
    sa, series_a, ca = run_variant("locked", settings, device, log, check)
    sb, series_b, cb = run_variant("passive", settings, device, log, check)
    best_shaper = min(sa["zv"]["residual_m"], sa["zvd"]["residual_m"])
    out = {"residual_open_loop_m": sa["open_loop"]["residual_m"], "residual_shaped_m": best_shaper,
           "residual_optimized_m": sa["optimized"]["residual_m"], "move_time_s": MOVE_TIME,
           "residual_zv_m": sa["zv"]["residual_m"], "residual_zvd_m": sa["zvd"]["residual_m"],
           "elbow_rate_open_loop": sb["open_loop"]["elbow_rate"], "elbow_rate_optimized": sb["optimized"]["elbow_rate"],
           "settings": vars(settings).copy(), "locked": sa, "passive": sb}
    for m in METHODS:
        out[f"peak_torque_{m}_nm"] = sa[m]["peak_torque_nm"]
        out[f"settle_time_{m}_s"] = sa[m]["settle_time_s"]
    out["goal_a_met"] = bool(out["residual_optimized_m"] * 10 <= out["residual_open_loop_m"]
                             and out["residual_optimized_m"] < best_shaper)
    out["goal_b_met"] = bool(out["elbow_rate_optimized"] <= 0.01 * out["elbow_rate_open_loop"])
    if check is not None:
        out["check"] = {"settings": vars(check).copy(), "locked": ca, "passive": cb}
    return out, {"locked": series_a, "passive": series_b}
