"""SolverOptions.coordinates (issue 16 item 8): scene files and make_solver pick the joint-coordinate solver for a
rigid tree; it converges to the same motion as the nodal formulation; flexible scenes and GeneralizedAlpha refuse
it in one line."""
import pathlib

import numpy as np
import pytest

from flexwarp.cli import main
from flexwarp.errors import InputError
from flexwarp.scenes import two_link
from flexwarp.solver import GeneralizedAlpha, JointCoordinates, SolverOptions, make_solver
from flexwarp.studies.scene_run import run_scene

URDF = "examples/urdf/two_link.urdf"


def _rigid_scene(tmp_path, coordinates, dt):
    path = tmp_path / f"rigid_{coordinates}_{dt:g}.toml"

    path.write_text(f"""
[scene]
name = "urdf_rigid"
gravity = [0.0, 0.0, -9.81]
urdf = "{pathlib.Path(URDF).resolve()}"

[urdf_joints.joint1]
drive = {{ type = "rest_to_rest", amplitude = 1.0, duration = 0.5 }}

[record]
frames = ["link1", "tool"]

[solver]
dt = {dt}
t_end = 0.4
coordinates = "{coordinates}"
""")
    return path


def test_scene_file_joint_coordinates_converge_to_the_nodal_motion(tmp_path, device):
    """The tool tip of the rigid URDF arm: joint vs nodal coordinates differ at O(h^2) (generalized-alpha on two
    different unknowns of the same motion), so the difference falls ~4x when h halves."""
    diffs = []
    for dt in (4e-3, 2e-3):
        tips = {c: run_scene(str(_rigid_scene(tmp_path, c, dt)), device=device).positions[0, -1, 1]
                for c in ("nodal", "joint")}
        diffs.append(np.linalg.norm(tips["joint"] - tips["nodal"]))
    assert diffs[0] > 0.0
    assert 2.8 < diffs[0] / diffs[1] < 5.5, diffs


def test_make_solver_follows_the_option(device):
    model, _ = two_link(model="RR")[0].finalize(batch=1, device=device)
    assert isinstance(make_solver(model, SolverOptions(dt=1e-3, coordinates="joint")), JointCoordinates)
    assert isinstance(make_solver(model, SolverOptions(dt=1e-3)), GeneralizedAlpha)
    with pytest.raises(InputError, match="make_solver"):
        GeneralizedAlpha(model, SolverOptions(dt=1e-3, coordinates="joint"))
    with pytest.raises(InputError, match="coordinates"):
        SolverOptions(dt=1e-3, coordinates="minimal")


def test_flexible_scene_with_joint_coordinates_is_one_line(tmp_path, capsys):
    text = open("examples/scenes/two_link.toml").read().replace("rho_inf = 0.5", 'rho_inf = 0.5\ncoordinates = "joint"')
    path = tmp_path / "ff_joint.toml"
    path.write_text(text)
    assert main(["run", str(path), "--t-end", "0.01", "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "joint" in err[0], err


def test_resumed_joint_run_agrees_with_the_uninterrupted_one(tmp_path):
    """A scene run on joint coordinates, checkpointed at 0.2 s and resumed to 0.4 s, agrees with the uninterrupted
    run to the Newton tolerance (not bit for bit: the iteration matrix JointCoordinates keeps between steps is not
    in the checkpoint; scene_run's docstring says so) and ends at the same time and step count."""
    path = str(_rigid_scene(tmp_path, "joint", 4e-3))
    full = run_scene(path, t_end=0.4)
    ck = str(tmp_path / "ck.npz")
    run_scene(path, t_end=0.2, checkpoint=ck)
    res = run_scene(path, t_end=0.4, resume=ck)
    assert res.positions.shape == full.positions.shape and np.all(res.status == 0)
    np.testing.assert_allclose(res.final_state["time"], full.final_state["time"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.final_state["q"], full.final_state["q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.positions, full.positions, rtol=0, atol=1e-9)
