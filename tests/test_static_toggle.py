"""Arc length through the snap-through of Williams' toggle frame (formulation Sec. 14.5, 14.6): every point of the
load-deflection path against P(w) of the planar Reissner beam equations solved independently (SciPy solve_bvp,
flexwarp/verify/static_robustness.py::toggle_load), converging at order 2 in the element size."""
import numpy as np
from scipy.interpolate import CubicSpline

from flexwarp.solver import solve_static
from flexwarp.verify import static_robustness as cases

H = cases.TOGGLE_RISE


def test_toggle_frame_path_matches_the_reissner_bvp_at_order_two(device):
    grid = np.linspace(0, 1.5 * H, 46)
    reference = CubicSpline(grid, cases.toggle_load(grid))
    fine = np.linspace(0, 1.5 * H, 2001)
    p_lim = reference(fine[fine < H]).max()
    errors, tops = [], []
    for n in (10, 20):
        b, apex = cases.toggle_frame(n, 60.0)
        model, state = b.finalize(device=device)
        res = solve_static(model, state, load_steps=20, method="arc_length")
        assert res.converged.all()
        w = H - res.positions[:, 0, apex, 1]
        p = res.load_factor[:, 0] * 60.0
        sel = w <= 1.5 * H
        assert sel.sum() > 30 and np.all(np.diff(w[sel]) > 0)
        errors.append(np.abs(p[sel] - reference(w[sel])).max())
        k = int(np.argmax(np.where(w < H, p, -np.inf)))
        tops.append(p[k])
        # past the limit load the path comes down (snap-through) before the frame stiffens again
        assert p[sel][k:].min() < 0.97 * p[k]
    assert errors[1] < 0.01 * p_lim
    order = np.log2(errors[0] / errors[1])
    assert 1.8 < order < 2.3, (errors, order)
    assert abs(tops[1] - p_lim) < 0.01 * p_lim
