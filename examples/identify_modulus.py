"""Identification: recover a beam's Young's modulus and a joint's viscous damping from a noisy tip trace, by
gradient-based least squares (a trust-region Gauss-Newton) with the Jacobian from the forward sensitivities.

The FF two-link arm of examples/design_sweep.py (aluminium tubes 30 x 1.5 mm, 0.5 kg payload, passive damped
elbow) starts at rest, undeformed, and makes a rest-to-rest quarter turn of joint 1 in 2 s: the links sag and
vibrate under gravity (their stiffness sets the sag and the frequencies) and the elbow swings (its damping sets the
decay). The "measurement" is a simulation with E = 68.9 GPa and c = 0.5 N m s/rad plus Gaussian noise (1 mm) on
the tip's x, y, z. The fit starts from E = 50 GPa, c = 2 N m s/rad, with theta = (relative change of the sectional
stiffness, change of the elbow damping) of one model (flexwarp.derivatives.Param.scale / Param.direction), and gets
the residual Jacobian d y / d theta from flexwarp.derivatives.sensitivities (one forward run with sensitivities per
evaluation). The fit is continued over growing windows of the trace (1/4, 1/2, all) so that the phase of the
vibration never slips by a period between evaluations.

    python examples/identify_modulus.py [--noise 1e-3] [--out identify_modulus_out] [--quick]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

E_TRUE, C_TRUE = 68.9e9, 0.5
E_START, C_START = 50e9, 2.0


def arm(e_modulus, damping, elements, device):
    """The FF arm with aluminium of modulus e_modulus and elbow damping [N m s/rad]; (model, state, handles)."""
    from flexwarp.scenes.two_link_arm import TwoLinkSpec, two_link
    from flexwarp.sections import Material

    spec = TwoLinkSpec(model="FF", elements=elements, d_outer=0.030, d_inner=0.027,
                       material=Material(E=e_modulus, nu=0.33, rho=2700.0), drive="rest-to-rest",
                       drive_amplitude=math.pi / 2, drive_duration=2.0, joint_damping=damping, payload=0.5)
    b, hd = two_link(spec)
    model, state = b.finalize(device=device)
    return model, state, hd


def make_rollout(model, hd, dt, params):
    from flexwarp.derivatives import NodePoint, Rollout
    from flexwarp.solver import SolverOptions

    return Rollout(model, SolverOptions(dt=dt, rho_inf=0.5), outputs=[NodePoint(hd.tip_node, tuple(hd.tip_offset))],
                   params=params, initialize=True)


def measurement(args, elements, dt, steps, rng):
    model, state, hd = arm(E_TRUE, C_TRUE, elements, args.device)
    y, _ = make_rollout(model, hd, dt, []).run(state, steps=steps, record=False)
    return y[0] + rng.normal(scale=args.noise, size=y[0].shape)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--noise", type=float, default=1e-3, help="standard deviation of the tip measurement [m]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="identify_modulus_out", help="output directory")
    ap.add_argument("--device", default="cpu", help="Warp device")
    ap.add_argument("--quick", action="store_true", help="toy size: 2 elements per link, dt 2e-2 s, 3 s (seconds)")
    args = ap.parse_args(argv)

    from scipy.optimize import least_squares

    from flexwarp.derivatives import Param, sensitivities
    from flexwarp.io import atomic
    from flexwarp.runtime import init_warp

    init_warp()
    elements, dt, t_end = (2, 2e-2, 3.0) if args.quick else (4, 1e-2, 4.0)
    steps = int(round(t_end / dt))
    t0 = time.perf_counter()
    data = measurement(args, elements, dt, steps, np.random.default_rng(args.seed))
    model, state, hd = arm(E_START, C_START, elements, args.device)
    damp = np.zeros((model.n_joint, 3))
    damp[hd.joint2, 0] = 1.0
    rollout = make_rollout(model, hd, dt, [Param.scale("elem_stiffness", name="E_scale"),
                                           Param.direction("elbow_damping", joint_damping=damp)])
    calls = dict(sim=0)
    cache = {}

    def evaluate(theta, n):
        key = (tuple(theta), n)
        if key not in cache:
            y, dy, _ = sensitivities(rollout, state, theta=theta[None], steps=n)
            calls["sim"] += 1
            cache.clear()
            cache[key] = ((y[0] - data[:n]).ravel(), dy[0].reshape(-1, 2))
        return cache[key]

    theta = np.zeros(2)
    windows = []
    for frac in (0.25, 0.5, 1.0):  # continuation over growing windows of the trace
        n = int(round(frac * steps))
        res = least_squares(lambda th, n=n: evaluate(th, n)[0], theta, jac=lambda th, n=n: evaluate(th, n)[1],
                            method="trf", bounds=([-0.9, -C_START], [10.0, 50.0]), x_scale=[0.1, 0.1],
                            xtol=1e-10, ftol=1e-12, gtol=1e-12)
        theta = res.x
        windows.append(dict(steps=n, E=E_START * (1 + theta[0]), c=C_START + theta[1], nfev=int(res.nfev)))
    e_fit, c_fit = E_START * (1 + res.x[0]), C_START + res.x[1]
    dof = res.fun.size - 2
    sigma2 = float(res.fun @ res.fun) / dof
    cov = np.linalg.inv(res.jac.T @ res.jac) * sigma2
    se = np.sqrt(np.diag(cov))
    se_e, se_c = E_START * se[0], se[1]
    print(f"{steps} steps of {dt:g} s, {elements} elements, tip noise {args.noise * 1e3:g} mm (rms of the fit "
          f"residual {np.sqrt(sigma2) * 1e3:.3f} mm)")
    print(f"{'':>18} {'true':>12} {'start':>12} {'fitted':>12} {'1-sigma':>10} {'error/sigma':>12}")
    print(f"{'E [GPa]':>18} {E_TRUE / 1e9:>12.3f} {E_START / 1e9:>12.3f} {e_fit / 1e9:>12.4f} {se_e / 1e9:>10.4f} "
          f"{(e_fit - E_TRUE) / se_e:>12.2f}")
    print(f"{'c [N m s/rad]':>18} {C_TRUE:>12.4f} {C_START:>12.4f} {c_fit:>12.5f} {se_c:>10.5f} "
          f"{(c_fit - C_TRUE) / se_c:>12.2f}")
    for w in windows:
        print(f"  window of {w['steps']} steps: E = {w['E'] / 1e9:.4f} GPa, c = {w['c']:.5f} N m s/rad, "
              f"{w['nfev']} evaluations")
    print(f"least squares (trust region): {calls['sim']} simulations with sensitivities in all ({res.message})")
    summary = dict(quick=args.quick, steps=steps, dt=dt, elements=elements, noise=args.noise,
                   E=dict(true=E_TRUE, start=E_START, fitted=e_fit, sigma=se_e),
                   damping=dict(true=C_TRUE, start=C_START, fitted=c_fit, sigma=se_c),
                   residual_rms=float(np.sqrt(sigma2)), simulations=calls["sim"], windows=windows,
                   success=bool(res.success), wall_s=time.perf_counter() - t0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    print(f"summary: {out / 'summary.json'} ({summary['wall_s']:.1f} s)")
    return 0 if res.success else 3


if __name__ == "__main__":
    sys.exit(main())
