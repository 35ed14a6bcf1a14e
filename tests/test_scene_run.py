"""Running scenes: checkpoints resume bit for bit, refuse another scene or other settings, take t_end, dt and
batch from the checkpoint, are written on Ctrl-C; oversized recordings are refused before memory is taken."""
import signal

import numpy as np
import pytest
from scene_cases import SCENES, TWO_LINK

from flexwarp.errors import InputError
from flexwarp.io.scene_loader import load_scene
from flexwarp.solver import GeneralizedAlpha
from flexwarp.studies.scene_run import RunInterrupted, run_scene


# ---------------------------------------------------------------------------------------------------------------
# checkpoints
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["spatial_arm", "four_bar"])
def test_checkpoint_resume_is_bit_for_bit(tmp_path, name, device):
    path = SCENES / f"{name}.toml"
    scene = load_scene(path)
    dt = scene[2].dt
    n = 40
    full = run_scene(scene, batch=3, t_end=n * dt, device=device)
    ck = tmp_path / "ck.npz"
    part = run_scene(load_scene(path), batch=3, t_end=n * dt, checkpoint=ck, checkpoint_every=17, device=device)
    np.testing.assert_array_equal(part.positions, full.positions)
    # ck now holds the end state; an interrupted run: checkpoint at step 17, then resume in a fresh solver
    run_scene(load_scene(path), batch=3, t_end=17 * dt, checkpoint=ck, device=device)
    rest = run_scene(load_scene(path), batch=None, t_end=n * dt, resume=ck, device=device)
    assert rest.steps_run == n - 17 and rest.batch == 3
    for k in ("positions", "rotations", "newton_iters", "pose0", "t", "status", "fail_time"):
        np.testing.assert_array_equal(getattr(rest, k), getattr(full, k), err_msg=k)
    for k, v in full.final_state.items():
        np.testing.assert_array_equal(rest.final_state[k], v, err_msg=f"State.{k}")


def test_checkpoint_refuses_other_scene_and_settings(tmp_path, device):
    ck = tmp_path / "ck.npz"
    run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.05, checkpoint=ck, device=device)
    with pytest.raises(InputError, match="different scene"):
        run_scene(load_scene(TWO_LINK.replace("d_inner = 0.027", "d_inner = 0.026")), t_end=0.1, resume=ck)
    with pytest.raises(InputError, match=r"--dt: expected the checkpoint's dt = 0.01"):
        run_scene(load_scene(SCENES / "two_link.toml"), dt=0.005, t_end=0.1, resume=ck)
    with pytest.raises(InputError, match=r"--batch: expected the checkpoint's batch 1, got 2"):
        run_scene(load_scene(SCENES / "two_link.toml"), batch=2, t_end=0.1, resume=ck)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a readable .npz"):
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.1, resume=tmp_path / "junk.npz")


def test_recording_too_large_is_refused():
    with pytest.raises(InputError, match=r"record: .* GiB; expected at most 4 GiB"):
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=5e5)  # 5e7 steps: within the step budget
    with pytest.raises(InputError, match=r"--dt/--t-end: .* steps, more than"):
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=1e9)





def interrupt_after(monkeypatch, n):
    """Ctrl-C (SIGINT) right after the n-th solver step from now."""
    step, count = GeneralizedAlpha.step, [0]

    def stepped(self, state):
        step(self, state)
        count[0] += 1
        if count[0] == n:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(GeneralizedAlpha, "step", stepped)


def test_ctrl_c_writes_the_checkpoint_and_resume_takes_its_settings(tmp_path, monkeypatch, device):
    """A run with dt, t_end and batch other than the scene's, interrupted after step 11: the checkpoint holds step
    11; resuming with nothing given continues with the checkpoint's settings to its t_end, bit for bit."""
    path, ck = SCENES / "two_link.toml", tmp_path / "ck.npz"
    full = run_scene(load_scene(path), batch=2, dt=0.02, t_end=0.6, device=device)
    interrupt_after(monkeypatch, 11)
    with pytest.raises(RunInterrupted) as e:
        run_scene(load_scene(path), batch=2, dt=0.02, t_end=0.6, checkpoint=ck, device=device)
    assert e.value.step == 11 and e.value.checkpoint == ck and abs(e.value.time - 0.22) < 1e-12
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler is given back
    monkeypatch.undo()
    with np.load(ck) as z:
        assert int(z["step"]) == 11 and list(z["frames"]) == ["link1.end", "link2.end"]
    rest = run_scene(load_scene(path), batch=None, resume=ck, device=device)
    assert rest.dt == 0.02 and rest.batch == 2 and rest.steps_run == 30 - 11
    for k in ("positions", "rotations", "newton_iters", "pose0", "t", "status", "fail_time"):
        np.testing.assert_array_equal(getattr(rest, k), getattr(full, k), err_msg=k)
    for k, v in full.final_state.items():
        np.testing.assert_array_equal(rest.final_state[k], v, err_msg=f"State.{k}")


def test_ctrl_c_without_checkpoint_stops_after_the_step(monkeypatch, device):
    interrupt_after(monkeypatch, 3)
    with pytest.raises(RunInterrupted) as e:
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.5, device=device)
    assert e.value.step == 3 and e.value.checkpoint is None


def test_resume_with_a_longer_t_end_and_a_scene_with_another_solver_setting(tmp_path, device):
    ck = tmp_path / "ck.npz"
    run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.05, checkpoint=ck, device=device)
    longer = run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.08, resume=ck, device=device)
    assert longer.steps_run == 3 and longer.step[-1] == 8
    with pytest.raises(InputError, match=r"solver\.rho_inf: expected the checkpoint's rho_inf = 0\.5"):
        run_scene(load_scene(TWO_LINK.replace("rho_inf = 0.5", "rho_inf = 0.8")), resume=ck, device=device)
    with pytest.raises(InputError, match=r"--t-end: expected a time >= the checkpoint's 0.05 s, got 0.02"):
        run_scene(load_scene(SCENES / "two_link.toml"), t_end=0.02, resume=ck, device=device)
