"""bench/peers_gpu.py --quick on the CPU: the flexwarp rows against their independent references (the pendulum's
scipy ODE, the tube's Euler-Bernoulli modal solution), the skip lines of absent peers and of a flexwarp variant the
solver does not have, and - where `newton` imports - Newton's rows."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "bench" / "peers_gpu.py"


def run_quick(tmp_path, *extra):
    res = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--device", "cpu", "--out", str(tmp_path), *extra],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    table = (tmp_path / "peers_cpu.md").read_text()
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()
            if line.startswith("| pendulum") or line.startswith("| tube")]
    return res.stdout, table, rows


def rows_of(rows, case, peer):
    return [r for r in rows if r[0] == case and r[1].startswith(peer)]


def test_flexwarp_side_and_skip_lines_without_peers(tmp_path):
    out, table, rows = run_quick(tmp_path, "--without", "newton,mujoco,mujoco_warp",
                                 "--flexwarp-variants", "default,dense,joint")
    assert "commit" in table and "cpu" in table.splitlines()[0]
    assert "Newton (pendulum): `import newton` not available - skipped" in out
    assert "Newton (rod): `import newton` not available - skipped" in out
    assert "MuJoCo Warp (pendulum)" in table and "skipped" in table
    assert not rows_of(rows, "pendulum", "Newton") and not rows_of(rows, "tube", "Newton")
    # the HOOK: a variant SolverOptions has runs as its own row, one it lacks is one line
    pend = {r[1]: r for r in rows_of(rows, "pendulum", "flexwarp")}
    assert set(pend) >= {"flexwarp default", "flexwarp dense"}
    from flexwarp.solver import SolverOptions

    if "coordinates" not in SolverOptions.__dataclass_fields__:
        assert "flexwarp variant 'joint': SolverOptions has no coordinates - skipped" in out
    else:  # the joint-coordinate row is there (and checked against the ODE below like the others)
        assert "flexwarp joint" in pend, sorted(pend)
    for r in pend.values():  # 20 steps at h = 1e-3 against the scipy ODE: second order, float64
        assert float(r[9]) < 1e-8, r
        assert float(r[5]) > 0
    tube = rows_of(rows, "tube", "flexwarp")
    assert len(tube) == 3
    errs = {(r[2].split()[0], r[3]): float(r[9]) for r in tube}  # (elements, h) -> max |z - z_ref| / static
    assert errs[("10", "0.001")] < 2e-2 and errs[("10", "0.001")] < errs[("10", "0.01")]
    eb = float(re.search(r"Euler-Bernoulli modal solution .* differs from the reference by ([0-9.e+-]+)",
                         table).group(1))
    assert eb < 5e-3  # the converged reference against the analytic linear beam (independent)


def test_newton_rows_where_newton_imports(tmp_path):
    pytest.importorskip("newton")
    out, table, rows = run_quick(tmp_path, "--without", "mujoco_warp")
    assert "newton 1." in table.splitlines()[0]
    for peer in ("Newton Featherstone", "Newton XPBD"):
        (r,) = rows_of(rows, "pendulum", peer)
        assert float(r[5]) > 0 and float(r[9]) < 5e-3, r  # float32, first order: measured 8e-5 and 3e-4
    (r,) = rows_of(rows, "tube", "Newton rod VBD")
    assert float(r[5]) > 0 and float(r[9]) > 0, r
