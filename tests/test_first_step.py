"""Inputs already on at t = 0 (formulation Sec. 5.6): a soft, finely meshed rod starting under tendon tension or a
dead end moment gets huge consistent initial accelerations (5.9), the predictor (5.4) extrapolates them and Newton
diverges from there; the instance is retried within the step from the conservative predictor (5.12). Each case is
checked against the same run at a 10x smaller step (whose first step converges from the ordinary predictor), and
a failing instance is still contained while the others are bit for bit those of runs without it."""
import numpy as np
import pytest

from flexwarp.builder import SceneBuilder
from flexwarp.cli import main
from flexwarp.finalize import finalize_batch
from flexwarp.kernels.codes import Status
from flexwarp.sections import Material, Section
from flexwarp.solver import GeneralizedAlpha, SolverOptions
from flexwarp.solver.options import alpha_coefficients

SILICONE = Material(E=1.0e6, nu=0.45, rho=1100.0)
ROD = Section.circle(0.02)
MAX_ITER = 25


def soft_rod(kind, value, n_elem=20):
    """The rod of docs/formulation.md Sec. 11 (E = 1 MPa, d = 20 mm, L = 0.4 m), clamped, weightless."""
    b = SceneBuilder(gravity=(0.0, 0.0, 0.0))
    beam = b.add_beam((0, 0, 0), (0.4, 0, 0), n_elem, ROD, SILICONE, name="rod")
    b.add_joint("rigid", None, beam.first)
    if kind == "tendon":
        b.add_tendon(beam, offset=(0.0, 0.008), tension=value)
    else:
        b.add_load(beam.nodes[-1], moment=(0.0, value, 0.0))
    return b


def tip_track(builder, h, device, t_end=0.5, every=0.01):
    """Tip displacement every `every` s, the Newton iterations of each step (one instance), the final state and
    the largest initial acceleration."""
    model, state = builder.finalize(device=device)
    tip0 = state.positions[0, -1].copy()
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, max_iter=MAX_ITER))
    sim.initialize(state)
    acc0 = np.abs(state.vdot.numpy()).max()
    k_rec, track, iters = int(round(every / h)), [], []
    for k in range(int(round(t_end / h))):
        sim.step(state)
        assert state.status.numpy()[0] == 0, f"step {k} at h = {h} failed"
        iters.append(int(state.newton_iters.numpy()[0]))
        if (k + 1) % k_rec == 0:
            track.append(state.positions[0, -1] - tip0)
    return np.array(track), np.array(iters), state, acc0


def test_cause_is_the_predictor_extrapolating_the_initial_accelerations(device):
    """Without the retry the first step fails; the predictor (5.4) turns the tip by h^2 (1/2 - beta + beta alpha_f /
    (1 - alpha_m)) vdot_0 = 0.94 rad, while the converged first step (with the retry) turns it by 0.034 rad."""
    h = 1e-2
    model, state = soft_rod("tendon", 0.5).finalize(device=device)
    plain = GeneralizedAlpha(model, SolverOptions(dt=h, max_iter=MAX_ITER), retry=False)
    plain.initialize(state)
    am, af, _, beta = alpha_coefficients(0.5)
    predicted = h * h * (0.5 - beta + beta * af / (1 - am)) * state.vdot.numpy()[0, -6:]
    plain.step(state)
    assert state.status.numpy()[0] == Status.NOT_CONVERGED
    model, state = soft_rod("tendon", 0.5).finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=h, max_iter=MAX_ITER))
    sim.initialize(state)
    sim.step(state)
    assert state.status.numpy()[0] == 0
    converged = h * sim.ws.dq.numpy()[0, 6 * (model.n_node - 1) : 6 * model.n_node]
    assert 0.9 < np.linalg.norm(predicted[3:]) < 1.0
    assert 0.02 < np.linalg.norm(converged[3:]) < 0.05


@pytest.mark.parametrize("kind,value,tol", [("tendon", 0.5, 0.06), ("moment", 0.004, 0.025)])
def test_soft_rod_loaded_at_t0_converges_and_matches_a_ten_times_smaller_step(kind, value, tol, device):
    """0.5 N of tendon tension at an 8 mm offset (or the equal dead end moment 0.004 N m) from t = 0: the initial
    angular accelerations are ~5e4 rad/s^2; at h = 1e-2 the first step's ordinary solve fails (its iteration count
    exceeds max_iter: it was retried) and the retry converges; the tip's path over 1 s agrees with h = 1e-3 (every
    step converging from the ordinary predictor) to the discretisation error of h = 1e-2. Measured (largest
    difference / largest displacement): moment 1.70% here and 1.66-1.70% at 1/10 to 1/2 of the load, which need
    no retry; tendon 4.6% here, 2.9% at 0.3 N (retried), 1.8-2.2% at 0.05-0.2 N (not retried): the error grows
    smoothly with the load (compression and follower moment), with no jump where the retry sets in."""
    coarse, it_c, _, acc0 = tip_track(soft_rod(kind, value), 1e-2, device, t_end=1.0)
    assert 3e4 < acc0 < 1e5
    fine, it_f, _, _ = tip_track(soft_rod(kind, value), 1e-3, device, t_end=1.0)
    assert it_c[0] > MAX_ITER  # the first solve failed and was retried within the step
    assert it_f.max() <= MAX_ITER  # the reference needed no retry
    scale = np.abs(fine).max()
    assert scale > 0.07  # a large motion (the tip moves 18% of the length)
    assert np.abs(coarse - fine).max() < tol * scale


def test_retry_does_not_change_steps_that_converge_and_failures_stay_contained(device):
    """Three instances in one batch: no tension (converges from the ordinary predictor), 0.5 N at t = 0 (retried at
    the first step) and 1e5 N (fails both attempts): the first two equal runs of their own bit for bit, the third
    is flagged at the first step and frozen at its initial state."""
    builders = [soft_rod("tendon", t) for t in (0.0, 0.5, 1e5)]
    model, state = finalize_batch(builders, device=device)
    pose0 = state.pose.numpy()[2].copy()
    sim = GeneralizedAlpha(model, SolverOptions(dt=1e-2, max_iter=MAX_ITER))
    sim.initialize(state)
    for _ in range(10):
        sim.step(state)
    st = state.status.numpy()
    assert st[0] == 0 and st[1] == 0 and st[2] != 0 and state.frozen.numpy()[2] == 1
    assert state.fail_time.numpy()[2] == pytest.approx(1e-2) and state.newton_iters.numpy()[2] == 2 * MAX_ITER
    np.testing.assert_array_equal(state.pose.numpy()[2], pose0)
    for b, t in ((0, 0.0), (1, 0.5)):
        _, iters, alone, _ = tip_track(soft_rod("tendon", t), 1e-2, device, t_end=0.1)
        np.testing.assert_array_equal(state.pose.numpy()[b], alone.pose.numpy()[0])
        np.testing.assert_array_equal(state.v.numpy()[b], alone.v.numpy()[0])
        assert state.newton_iters.numpy()[b] == iters[-1]
        assert (iters[0] > MAX_ITER) == (t > 0.0)


ARM = """
[scene]
name = "tendon_arm"
gravity = [0, 0, -9.81]

[materials.silicone]
E = 1.0e6
nu = 0.45
rho = 1100

[[beam]]
name = "arm"
start = [0.0, 0.0, 0.0]
end = [0.4, 0.0, 0.0]
elements = 6
section = { type = "circle", d = 0.02 }
material = "silicone"

[[joint]]
type = "rigid"
parent = "ground"
child = "arm.start"

[[tendon]]
beam = "arm"
offset = [0.0, 0.008]
tension = 2.0

[record]
frames = ["arm.end"]

[solver]
dt = 1e-2
t_end = 0.5
"""


def test_scene_file_with_initial_tension_runs_under_flexwarp_run(tmp_path, device):
    """A 6-element silicone arm with 2 N of tendon tension from t = 0 (the run failed at its first step before
    Sec. 5.6): `flexwarp run` exits 0 at dt = 1e-2, and its recorded tip path agrees with dt = 1e-3 to 3% of the
    largest displacement."""
    scene = tmp_path / "arm.toml"
    scene.write_text(ARM)
    paths = {}
    for dt in ("1e-2", "1e-3"):
        paths[dt] = tmp_path / f"run_{dt}.npz"
        assert main(["run", str(scene), "--dt", dt, "--out", str(paths[dt]), "--quiet", "--device", str(device)]) == 0
    coarse, fine = np.load(paths["1e-2"]), np.load(paths["1e-3"])
    assert coarse["newton_iters"].max() > MAX_ITER and fine["newton_iters"].max() <= MAX_ITER
    at = np.searchsorted(fine["t"], coarse["t"] - 1e-9)
    np.testing.assert_allclose(fine["t"][at], coarse["t"], atol=1e-9)
    d_c = coarse["positions"][0, :, 0] - coarse["positions"][0, 0, 0]
    d_f = fine["positions"][0, at, 0] - fine["positions"][0, 0, 0]
    scale = np.abs(d_f).max()
    assert scale > 0.05
    assert np.abs(d_c - d_f).max() < 0.03 * scale


def bang_bang_failures(device, n_env=8, n_steps=150, seed=7):
    """Failed instance-steps of SoftArmEnv at dt = 0.01 s (1 substep) under bang-bang tendon tensions."""
    import torch

    from flexwarp.envs.soft_arm_env import SoftArmEnv

    rng = np.random.default_rng(seed)
    env = SoftArmEnv(n_env, device=str(device), dt=0.01, substeps=1, episode_time=1e3, seed=1)
    env.reset(seed=1)
    tension, failures = np.zeros((n_env, 4)), 0
    for _ in range(n_steps):
        flip = rng.random((n_env, 4)) < 0.05
        tension = np.where(flip, env.max_tension - tension, tension)
        *_, info = env.step(torch.as_tensor(tension))
        failures += int(info["_failure"].sum())
    return failures


def test_damped_retry_keeps_the_soft_arm_env_running_at_twice_its_step(device, monkeypatch):
    """SoftArmEnv at dt = 0.01 s, 1 substep (its default is 0.005 s x 2), each of the four tendons flipping between
    0 and 1875 N with probability 0.05 per step, 8 instances x 1.5 s: a retry without the rotation limit (5.13)
    leaves failed instances (measured 3; 11 in 16 instances x 3 s, and without any retry all 16 failed there); the
    damped retry none (0 of 16 x 3 s too)."""
    import flexwarp.solver.generalized_alpha as ga

    assert bang_bang_failures(device) == 0
    monkeypatch.setattr(ga, "RETRY_MAX_ROTATION", 1e30)
    assert bang_bang_failures(device) > 0
