"""The tube question of examples/design_sweep.py answered by gradients: the lightest tube whose peak tip sag stays
under a bound for the heaviest payload, found by gradient-based optimisation instead of a grid of simulations.

Same arm and motion as the sweep: FF two-link arm of aluminium tubes, static equilibrium under gravity (elbow
held), then a rest-to-rest quarter turn of joint 1 in 2 s; the sag is the peak |z| of the tip over the run (the
largest payload is the worst case: the sweep's sag grows with the payload). Each evaluation is one forward run
plus one adjoint pass (flexwarp.derivatives: Rollout, vjp) and the static sensitivity of the initial equilibrium,
dx0/dtheta = -[K B^T; B 0]^-1 [dr/dtheta; 0] from flexwarp.linearize, so that

    dJ/dtheta = dJ/dtheta|x0 + (dJ/dx0) dx0/dtheta,    theta = (d_outer, wall).

Two questions: (a) the sweep's, wall fixed at 1.5 mm: Newton on sag(d) = bound; (b) diameter and wall free with
d/wall <= 50 (a thin-wall limit): SLSQP on the tube mass with the sag constraint. --check compares the gradient
with central differences of the whole simulation at the start design.

    python examples/design_by_gradient.py [--bound 0.03] [--payload 2.0] [--out design_by_gradient_out] [--quick]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

LENGTH = 3.0  # m of tube (two 1.5 m links)


class Problem:
    """Peak tip sag of the FF arm and its gradient in (d_outer, wall), counting the simulations."""

    def __init__(self, payload, elements, dt, t_end, device):
        self.payload, self.elements, self.dt, self.device = payload, elements, dt, device
        self.steps = int(round(t_end / dt))
        self.forward_runs = self.adjoint_runs = 0
        self.cache = {}

    def builder(self, d, wall):
        from flexwarp.scenes.two_link_arm import TwoLinkSpec, two_link
        from flexwarp.sections import ALUMINIUM_6061

        spec = TwoLinkSpec(model="FF", elements=self.elements, d_outer=d, d_inner=d - 2 * wall,
                           material=ALUMINIUM_6061, drive="rest-to-rest", drive_amplitude=math.pi / 2,
                           drive_duration=2.0, joint_damping=0.05, payload=self.payload)
        return two_link(spec)

    def directions(self, d, wall):
        """d(field)/d(d_outer) and d(field)/d(wall) of the stiffness and mass arrays (central differences of the
        section formulas, which are polynomials in d and wall)."""
        from flexwarp.derivatives import Param

        fields = ("elem_stiffness", "elem_mass", "node_mass")
        out = []
        for name, dd, dw in (("d_outer", 1e-6, 0.0), ("wall", 0.0, 1e-6)):
            hi = self.builder(d + dd, wall + dw)[0].instance_arrays()
            lo = self.builder(d - dd, wall - dw)[0].instance_arrays()
            step = 2 * (dd + dw)
            out.append(Param.direction(name, **{f: (hi[f] - lo[f]) / step for f in fields}))
        return out

    def static_sensitivity(self, rollout, model, state, held):
        """dx0/dtheta (nq, P) of the static equilibrium with the elbow coordinate `held` fixed."""
        from flexwarp.derivatives import linearize

        lin = linearize(model, state)
        nq, nc = model.nq, model.nc
        dr = np.stack([linearize(sm, state).residual[0] - lin.residual[0] for sm in rollout.pset.shifted_models()],
                      axis=1)
        keep = np.array([i for i in range(nq) if i != held])
        a = np.zeros((keep.size + nc, keep.size + nc))
        a[: keep.size, : keep.size] = lin.K[0][np.ix_(keep, keep)]
        a[: keep.size, keep.size :] = lin.B[0][:, keep].T
        a[keep.size :, : keep.size] = lin.B[0][:, keep]
        rhs = np.zeros((keep.size + nc, dr.shape[1]))
        rhs[: keep.size] = -dr[keep]
        dx = np.zeros((nq, dr.shape[1]))
        dx[keep] = np.linalg.solve(a, rhs)[: keep.size]
        return dx

    def evaluate(self, x, gradient=True):
        """(peak sag [m], d sag / d(d_outer, wall) [m/m] or None)."""
        key = (round(float(x[0]), 12), round(float(x[1]), 12))
        if key in self.cache and (self.cache[key][1] is not None or not gradient):
            return self.cache[key]
        from flexwarp.derivatives import NodePoint, Rollout, vjp
        from flexwarp.solver import SolverOptions, solve_static

        d, wall = key
        b, hd = self.builder(d, wall)
        model, state = b.finalize(device=self.device)
        solve_static(model, state, load_steps=2, hold=[hd.joint2])
        params = self.directions(d, wall) if gradient else []
        rollout = Rollout(model, SolverOptions(dt=self.dt, rho_inf=0.5), outputs=[NodePoint(hd.tip_node,
                          tuple(hd.tip_offset))], params=params)
        y, tape = rollout.run(state, steps=self.steps)
        self.forward_runs += 1
        z = y[0, :, 2]
        n = int(np.argmax(np.abs(z)))
        sag = float(abs(z[n]))
        grad = None
        if gradient:
            gy = np.zeros_like(y)
            gy[0, n, 2] = np.sign(z[n])
            _, gth, mu0 = vjp(rollout, tape, gy)
            self.adjoint_runs += 1
            held = 6 * model.n_node + int(model.joint_coord_adr.numpy()[hd.joint2])
            dx0 = self.static_sensitivity(rollout, model, state, held)
            grad = gth[0] + mu0[0, : model.nq] @ dx0
        self.cache[key] = (sag, grad)
        return sag, grad


def tube_mass(x, rho=2700.0):
    d, wall = x
    return rho * math.pi * (d * d - (d - 2 * wall) ** 2) / 4 * LENGTH


def tube_mass_grad(x, rho=2700.0):
    d, wall = x
    # m = rho pi (d w - w^2) L
    return np.array([rho * math.pi * wall * LENGTH, rho * math.pi * (d - 2 * wall) * LENGTH])


def fixed_wall(problem, bound, wall, d0, tol=1e-6, max_iter=12):
    """Newton (secant-safeguarded) on sag(d) = bound at fixed wall; returns (d, sag, iterations)."""
    d = d0
    for it in range(1, max_iter + 1):
        sag, g = problem.evaluate((d, wall))
        step = (sag - bound) / g[0]
        d_new = float(np.clip(d - step, 0.5 * d, 2.0 * d))
        if abs(d_new - d) < tol:
            return d_new, sag, it
        d = d_new
    return d, sag, max_iter


def free_wall(problem, bound, x0, d_over_wall=50.0):
    """SLSQP: min tube mass s.t. sag <= bound, d/wall <= d_over_wall, 20 mm <= d <= 70 mm, 0.5 <= wall <= 5 mm."""
    from scipy.optimize import minimize

    cons = [dict(type="ineq", fun=lambda x: bound - problem.evaluate(x)[0], jac=lambda x: -problem.evaluate(x)[1]),
            dict(type="ineq", fun=lambda x: d_over_wall * x[1] - x[0], jac=lambda x: np.array([-1.0, d_over_wall]))]
    scale = np.array([1e-2, 1e-3])  # optimise in cm and mm
    res = minimize(lambda s: tube_mass(s * scale), x0 / scale, jac=lambda s: tube_mass_grad(s * scale) * scale,
                   method="SLSQP", bounds=[(2.0, 7.0), (0.5, 5.0)],
                   constraints=[dict(type=c["type"], fun=lambda s, c=c: c["fun"](s * scale),
                                     jac=lambda s, c=c: c["jac"](s * scale) * scale) for c in cons],
                   options=dict(ftol=1e-9, maxiter=30))
    return res.x * scale, res


def check_gradient(problem, x, rel=1e-4):
    """Central differences of the whole simulation (static solve + run) against the adjoint gradient."""
    sag, g = problem.evaluate(x)
    fd = []
    for k in range(2):
        h = rel * x[k]
        e = np.zeros(2)
        e[k] = h
        fd.append((problem.evaluate(x + e, gradient=False)[0] - problem.evaluate(x - e, gradient=False)[0]) / (2 * h))
    return np.array(g), np.array(fd)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bound", type=float, default=0.03, help="allowed peak tip sag [m]")
    ap.add_argument("--payload", type=float, default=2.0, help="tip payload [kg] (the worst case of the sweep)")
    ap.add_argument("--wall", type=float, default=0.0015, help="wall of question (a) [m]")
    ap.add_argument("--out", default="design_by_gradient_out", help="output directory")
    ap.add_argument("--device", default="cpu", help="Warp device")
    ap.add_argument("--quick", action="store_true", help="toy size: 2 elements per link, dt 2e-2 s, 3 s (seconds)")
    args = ap.parse_args(argv)

    from flexwarp.io import atomic
    from flexwarp.runtime import init_warp

    init_warp()
    elements, dt, t_end = (2, 2e-2, 3.0) if args.quick else (8, 1e-2, 4.0)
    t0 = time.perf_counter()
    prob = Problem(args.payload, elements, dt, t_end, args.device)
    x0 = np.array([0.050, args.wall])
    g, fd = check_gradient(prob, x0)
    print(f"gradient check at d = {x0[0] * 1e3:.1f} mm, wall = {x0[1] * 1e3:.2f} mm: adjoint {g} m/m, central "
          f"differences of the simulation {fd}, relative difference {np.abs(g - fd).max() / np.abs(fd).max():.2e}")
    runs0 = prob.forward_runs
    d_a, sag_a, it_a = fixed_wall(prob, args.bound, args.wall, x0[0])
    runs_a = prob.forward_runs - runs0
    print(f"(a) wall {args.wall * 1e3:.2f} mm: d_outer = {d_a * 1e3:.2f} mm, sag {sag_a * 1e3:.2f} mm, tube "
          f"{tube_mass((d_a, args.wall)):.3f} kg, {runs_a} simulations (forward + adjoint each)")
    runs1 = prob.forward_runs
    x_b, res = free_wall(prob, args.bound, np.array([d_a, args.wall]))
    sag_b = prob.evaluate(x_b)[0]
    runs_b = prob.forward_runs - runs1
    print(f"(b) free wall (d/wall <= 50): d_outer = {x_b[0] * 1e3:.2f} mm, wall = {x_b[1] * 1e3:.2f} mm, sag "
          f"{sag_b * 1e3:.2f} mm, tube {tube_mass(x_b):.3f} kg, {runs_b} simulations, SLSQP: {res.message}")
    summary = dict(bound=args.bound, payload=args.payload, elements=elements, dt=dt, t_end=t_end, quick=args.quick,
                   gradient_check=dict(x=x0.tolist(), adjoint=g.tolist(), finite_difference=fd.tolist()),
                   fixed_wall=dict(wall=args.wall, d_outer=d_a, sag=sag_a, tube_mass=tube_mass((d_a, args.wall)),
                                   simulations=runs_a, newton_iterations=it_a),
                   free_wall=dict(d_outer=float(x_b[0]), wall=float(x_b[1]), sag=sag_b, tube_mass=tube_mass(x_b),
                                  simulations=runs_b, success=bool(res.success)),
                   forward_runs=prob.forward_runs, adjoint_runs=prob.adjoint_runs,
                   wall_s=time.perf_counter() - t0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    print(f"summary: {out / 'summary.json'} ({summary['wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
