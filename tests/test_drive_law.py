"""The kernel drive law (kernels.drive_law.drive_eval) against its NumPy twin (flexwarp.drive_law.drive_law), and
the twin's rates against finite differences of its q(t) (formulation Sec. 4.4)."""
import math

import numpy as np
import pytest
import warp as wp

from flexwarp.builder import Drive
from flexwarp.drive_law import drive_law
from flexwarp.kernels.codes import DriveKind
from flexwarp.kernels.drive_law import drive_eval

wp.set_module_options({"enable_backward": False})

# (q0, amplitude, duration or rate, phase) and a target (q, qdot, qddot) per kind; every DriveKind has cases
CASES = {
    DriveKind.PASSIVE: [((0.3, 1.0, 1.0, 0.0), None)],
    DriveKind.REST_TO_REST: [((0.3, 2 * math.pi, 2 * math.pi, 0.0), None), ((-1.0, 0.8, 0.5, 0.0), None)],
    DriveKind.CONSTANT_VELOCITY: [((-0.2, 0.0, 1.3, 0.0), None), ((0.0, 0.0, -4.0, 0.0), None)],
    DriveKind.SINE: [((0.1, 0.4, 2.0, 0.3), None), ((0.0, 1.5, 7.0, -1.0), None)],
    DriveKind.SPINUP: [((0.0, 6.0, 0.8, 0.0), None), ((0.5, -2.0, 3.0, 0.0), None)],
    DriveKind.TARGET: [((0.0, 0.0, 1.0, 0.0), (0.7, -0.2, 1.5))],
}
SWITCHES = (DriveKind.REST_TO_REST, DriveKind.SPINUP)  # their law changes at t = duration


@wp.kernel
def _eval_drive(
    kind: int,
    params: wp.vec4d,
    target: wp.vec3d,
    t_in: wp.array(dtype=wp.float64),
    q_out: wp.array(dtype=wp.vec3d),
):
    i = wp.tid()
    q, qd, qdd = drive_eval(kind, params, t_in[i], target)
    q_out[i] = wp.vec3d(q, qd, qdd)


def kernel_drive(kind, params, t, target, device):
    ts = wp.array(t, dtype=wp.float64, device=device)
    out = wp.zeros(len(t), dtype=wp.vec3d, device=device)
    tg = wp.vec3d(*(target if target is not None else (0.0, 0.0, 0.0)))
    wp.launch(_eval_drive, dim=len(t), inputs=[int(kind), wp.vec4d(*params), tg, ts], outputs=[out], device=device)
    return out.numpy().T.copy()


def sample_times(kind, params):
    """Many times over [0, 3 T] including the switch time T and its neighbouring floats."""
    span = 3.0 * params[2] if kind in SWITCHES else 4.0
    t = list(np.linspace(0.0, abs(span), 97))
    if kind in SWITCHES:
        tt = params[2]
        t += [tt, np.nextafter(tt, 0.0), np.nextafter(tt, 2 * tt), 0.5 * tt, tt * (1 - 1e-9), tt * (1 + 1e-9)]
    return np.array(sorted(t))


def test_every_drive_kind_has_cases():
    assert set(CASES) == set(DriveKind)


@pytest.mark.parametrize("kind", list(DriveKind), ids=lambda k: k.label)
def test_kernel_drive_law_equals_numpy_twin(kind, device):
    for params, target in CASES[kind]:
        t = sample_times(kind, params)
        got = kernel_drive(kind, params, t, target, device)
        want = np.array(drive_law(kind, params, t, target))
        assert got.shape == want.shape == (3, len(t))
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)
        if kind == DriveKind.PASSIVE:
            np.testing.assert_array_equal(got, 0.0)


@pytest.mark.parametrize("kind", [k for k in DriveKind if k not in (DriveKind.PASSIVE, DriveKind.TARGET)],
                         ids=lambda k: k.label)
def test_numpy_drive_rates_are_derivatives_of_q(kind):
    h = 1e-6  # truncation ~h^2 q''''/6 and round-off ~1e-16 q/h both stay below 1e-9 here
    for params, _ in CASES[kind]:
        t = sample_times(kind, params)
        t = t[t > 2 * h]
        if kind in SWITCHES:  # central differences across the switch see a jump in the third derivative
            t = t[np.abs(t - params[2]) > 2 * h]
        q, qd, qdd = drive_law(kind, params, t)
        qp, qdp, _ = drive_law(kind, params, t + h)
        qm, qdm, _ = drive_law(kind, params, t - h)
        np.testing.assert_allclose((qp - qm) / (2 * h), qd, rtol=0, atol=1e-8 * max(1.0, np.abs(qd).max()))
        np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd, rtol=0, atol=1e-8 * max(1.0, np.abs(qdd).max()))
        assert np.abs(qd).max() > 0 or kind == DriveKind.CONSTANT_VELOCITY


def test_rest_to_rest_and_spinup_hold_after_the_switch():
    q, qd, qdd = drive_law(DriveKind.REST_TO_REST, (0.3, 2.0, 1.5, 0.0), np.array([1.5, 2.0, 10.0]))
    np.testing.assert_array_equal(q, 2.3)
    np.testing.assert_array_equal(qd, 0.0)
    np.testing.assert_array_equal(qdd, 0.0)
    q, qd, qdd = drive_law(DriveKind.SPINUP, (0.0, 6.0, 0.8, 0.0), np.array([1.0, 2.0]))
    np.testing.assert_allclose(q, 6.0 * (np.array([1.0, 2.0]) - 0.4), rtol=1e-15)
    np.testing.assert_array_equal(qd, 6.0)
    np.testing.assert_array_equal(qdd, 0.0)


@pytest.mark.parametrize("drive, q0, qd0", [
    (Drive.rest_to_rest(2.0, 1.5, q0=0.3), 0.3, 0.0),
    (Drive.constant_velocity(1.3, q0=-0.2), -0.2, 1.3),
    (Drive.sine(0.4, 2.0, phase=0.3, q0=0.1), 0.1 + 0.4 * math.sin(0.3), 0.4 * 2.0 * math.cos(0.3)),
    (Drive.spinup(6.0, 0.8, q0=0.5), 0.5, 0.0),
    (Drive.target(0.7), 0.7, 0.0),
])
def test_builder_drive_starts_on_its_law(drive, q0, qd0):
    assert isinstance(drive.code, DriveKind) and drive.kind == drive.code.label
    assert drive.initial() == pytest.approx((q0, qd0), rel=1e-15, abs=1e-15)
    assert Drive(drive.kind, *drive.params()) == drive  # label and enum construct the same drive
