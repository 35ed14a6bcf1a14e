"""Figure of the six stability experiments (bench/stability.png): one panel each."""
from __future__ import annotations

import numpy as np

from flexwarp.io.atomic import savefig


def chart(path, res):
    """Six panels, one per experiment, of `stability_report.compute`'s results; written whole to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(17, 9.5))
    _methods_row(ax[0], res)
    _solver_row(ax[1], res)
    fig.tight_layout()
    savefig(fig, path, dpi=120)
    plt.close(fig)


def _methods_row(ax, res):
    """Panels 1-3: explicit vs implicit, floating frame vs SE(3) beam, rotation vector vs Lie group."""
    ex_div, ex_ok, ga_fine = (res["explicit"][k] for k in ("ex_div", "ex_ok", "ga_fine"))
    ex, lin, lin_g = (res["spinup"][k] for k in ("ex", "lin", "lin_g"))
    rv, rv_reset, lg = (res["rotation"][k] for k in ("rv", "rv_reset", "lg"))
    a = ax[0]
    a.semilogy(ex_div["t"], np.abs(ex_div["tip"][:, 2]) + 1e-12, "r-", label="symplectic Euler h = 1e-4")
    a.semilogy(ex_ok["t"], np.abs(ex_ok["tip"][:, 2]) + 1e-12, "b-", label="symplectic Euler h = 5e-6")
    a.semilogy(ga_fine["t"], np.abs(ga_fine["tip"][:, 2]) + 1e-12, "k--", label="generalized-alpha h = 1e-4")
    a.set_xlabel("t [s]")
    a.set_ylabel("|tip z| [m]")
    a.set_title("1. explicit vs implicit (FF arm)")
    a.set_ylim(1e-8, 1e3)
    a.legend(fontsize=8)
    a = ax[1]
    a.plot(ex["t"], ex["w"], "k-", label="SE(3) beam (flexwarp)")
    a.plot(lin_g["t"], lin_g["w"], "g--", label="linear + geometric stiffening")
    a.plot(lin["t"], lin["w"], "r-", label="linear floating frame (diverges)")
    a.set_ylim(-1.5, 1.0)
    a.set_xlabel("t [s]")
    a.set_ylabel("transverse tip deflection [m]")
    a.set_title("2. spin-up, w_s = 6 rad/s, T_s = 15 s")
    a.legend(fontsize=8)
    a = ax[2]
    a.semilogy(rv["t"], rv["error"] + 1e-16, "r-", label="rotation vector RK4, no reset")
    a.semilogy(rv_reset["t"], rv_reset["error"] + 1e-16, "b-", label="rotation vector RK4, reset past pi")
    a.semilogy(lg["t"], lg["error"] + 1e-16, "k-", label="Lie group (flexwarp)")
    a2 = a.twinx()
    a2.plot(rv["t"], rv["psi_norm"] / (2 * np.pi), "r:", lw=0.8)
    a2.set_ylabel("|psi| / 2 pi (no reset, dotted)")
    a.set_xlabel("t [s]")
    a.set_ylabel("rotation error [rad]")
    a.set_title("3. tumbling body, h = 1e-3 s")
    a.legend(fontsize=8, loc="lower right")


def _solver_row(ax, res):
    """Panels 4-6: conditioning, rho_inf = 1 oscillation, largest step."""
    cond, osc, table, labels, rhos = (res[k] for k in ("cond", "osc", "table", "labels", "rhos"))
    a = ax[0]
    for lab, rows in cond.items():
        hs = [r["h"] for r in rows]
        a.loglog(hs, [r["cond_unscaled"] for r in rows], "o-", label=f"{lab} unscaled")
        a.loglog(hs, [r["cond_scaled"] for r in rows], "s--", label=f"{lab} scaled")
        a.loglog(hs, [r["f32_err_unscaled"] for r in rows], "^:", label=f"{lab} float32 solve error, unscaled")
    a.set_xlabel("h [s]")
    a.set_ylabel("cond(S_t) / relative error")
    a.set_title("4. conditioning of the iteration matrix")
    a.legend(fontsize=7)
    a.grid(True, which="both", alpha=0.25)
    a = ax[1]
    for rho, style in ((1.0, "r-"), (0.8, "b-"), (0.5, "k-")):
        r = osc[("RR", rho)]
        a.plot(r["t"], r["acc"][:, -1], style, lw=0.6, label=f"rho_inf = {rho:g}")
    a.set_xlabel("t [s]")
    a.set_ylabel("elbow acceleration [rad/s^2]")
    a.set_title("5. RR arm, h = 1e-2: rho_inf = 1 keeps a period-2h oscillation")
    a.legend(fontsize=8)
    a = ax[2]
    for lab in labels:
        ys = [table[(lab, "lumped", r)]["h_ok"] or np.nan for r in rhos]
        a.semilogy(rhos, ys, "o-", label=lab)
    a.set_xlabel("rho_inf")
    a.set_ylabel("largest stable and converging h [s]")
    a.set_title("6. largest step over the 2 pi s benchmark (lumped)")
    a.legend(fontsize=8, ncol=2)
    a.grid(True, which="both", alpha=0.25)
