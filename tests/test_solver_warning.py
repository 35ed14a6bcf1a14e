"""The set-up warning of rho_inf = 1 with joint constraints (issue 17; formulation Sec. 5.3): emitted once by
GeneralizedAlpha for rho_inf = 1 with joints, not for rho_inf < 1 or a model without joints, and one line on the
command line."""
import os
import subprocess
import sys
import warnings

import pytest

from flexwarp.builder import SceneBuilder
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.solver.options import UndampedConstraintWarning


def model(with_joint, device):
    b = SceneBuilder()
    beam = b.add_beam((0, 0, 0), (1, 0, 0), 2, Section.rectangle(0.02, 0.02), Material(E=1e9, nu=0.3, rho=1e3))
    if with_joint:
        b.add_joint("revolute", None, beam.first, axis=(0, 1, 0))
    return b.finalize(device=device)[0]


@pytest.mark.parametrize("rho_inf, with_joint, warned", [(1.0, True, True), (0.9, True, False), (1.0, False, False)])
def test_rho_inf_one_with_joints_warns_at_set_up(rho_inf, with_joint, warned, device):
    m = model(with_joint, device)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        GeneralizedAlpha(m, SolverOptions(dt=1e-2, rho_inf=rho_inf))
    ours = [w for w in caught if issubclass(w.category, UndampedConstraintWarning)]
    assert len(ours) == (1 if warned else 0)
    if warned:
        text = str(ours[0].message)
        assert "bench/stability.py" in text and "rho_inf" in text and "\n" not in text
        assert ours[0].filename == __file__  # points at the caller


SCENE = """
[scene]
name = "pendulum"
[[body]]
name = "bob"
mass = 1.0
inertia = [0.01, 0.01, 0.01]
position = [0.5, 0.0, 0.0]
[[joint]]
type = "revolute"
parent = "ground"
child = "bob"
position = [0.0, 0.0, 0.0]
axis = [0.0, 1.0, 0.0]
[solver]
dt = 0.01
rho_inf = 1.0
"""


def test_the_command_line_prints_the_warning_in_one_line(tmp_path):
    scene = tmp_path / "pendulum.toml"
    scene.write_text(SCENE)
    env = {k: v for k, v in os.environ.items() if k not in ("FLEXWARP_WARP_WARNINGS", "PYTHONWARNINGS")}
    p = subprocess.run([sys.executable, "-m", "flexwarp", "run", str(scene), "--t-end", "0.02", "--quiet",
                        "--device", "cpu"], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if "rho_inf = 1" in ln]
    assert len(lines) == 1 and lines[0].startswith("flexwarp run: warning: rho_inf = 1"), p.stderr
    assert "UndampedConstraintWarning" not in p.stderr and "warn(" not in p.stderr
