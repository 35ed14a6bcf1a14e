"""Every example runs at a toy size: each examples/*.py with --quick, each examples/scenes/*.toml through
`python -m flexwarp run` for a few steps, in a temporary folder (the commands a user types, in subprocesses)."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
SCENES = sorted((ROOT / "examples" / "scenes").glob("*.toml"))
QUICK_PENDING: dict = {}
"""Examples that do not accept --quick yet: expected to fail (strict: the entry must go once they do)."""
T_END = 0.05  # s of simulated time per scene


def report(res) -> str:
    return f"exit {res.returncode}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"


def run(args, cwd, timeout=300):
    """The installed flexwarp (pip install -e .), as a user runs it; exit status 0 = every instance ran."""
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_there_are_examples():
    assert len(EXAMPLES) >= 2 and len(SCENES) >= 4


@pytest.mark.parametrize("script", [pytest.param(p, id=p.name, marks=[pytest.mark.xfail(
    strict=True, reason=QUICK_PENDING[p.name])] if p.name in QUICK_PENDING else []) for p in EXAMPLES])
def test_example_runs_quick(script, tmp_path, device):
    res = run([str(script), "--quick", "--device", device], cwd=tmp_path)
    assert res.returncode == 0, f"{script.name} --quick: {report(res)}"


@pytest.mark.parametrize("scene", SCENES, ids=[p.name for p in SCENES])
def test_scene_runs(scene, tmp_path, device):
    out = tmp_path / "run.npz"
    res = run(["-m", "flexwarp", "run", str(scene), "--t-end", str(T_END), "--quiet", "--device", device,
               "--out", str(out)], cwd=tmp_path)
    assert res.returncode == 0, f"{scene.name}: {report(res)}"
    assert out.is_file() and out.stat().st_size > 0
