"""The main job: the two-link command's output contract and the flexible models' sag physics (formulation Sec. 7.2)."""
import numpy as np
import pytest

from flexwarp.cli import main
from flexwarp.drive_law import drive_law
from flexwarp.errors import InputError
from flexwarp.kernels.codes import DriveKind
from flexwarp.scenes import TwoLinkSpec
from flexwarp.sections import Section
from flexwarp.studies import two_link

SPEC = TwoLinkSpec()


def static_sag(model, spec=SPEC):
    """Euler-Bernoulli static tip sag of the straight arm under gravity (joint 2 transmits bending)."""
    sec = Section.tube(spec.d_outer, spec.d_inner)
    ei = spec.material.E * sec.I2
    q = spec.material.rho * sec.A * 9.81
    l1, l2 = spec.length1, spec.length2
    if model == "FF":
        return q * (l1 + l2) ** 4 / (8 * ei)
    if model == "RF":
        return q * l2**4 / (8 * ei)
    if model == "FR":  # link 1 cantilever carrying the rigid link 2: tip force m2 g, moment m2 g L2 / 2
        p, m = q * l2, q * l2 * l2 / 2
        defl = q * l1**4 / (8 * ei) + p * l1**3 / (3 * ei) + m * l1**2 / (2 * ei)
        rot = q * l1**3 / (6 * ei) + p * l1**2 / (2 * ei) + m * l1 / ei
        return defl + rot * l2
    return 0.0


@pytest.mark.parametrize("model,elements", [("FF", 4), ("RF", 4), ("FR", 4)])
def test_released_straight_the_tip_swings_to_twice_the_static_sag(model, elements, device):
    res = two_link.run(model, elements, dt=5e-3, t_end=0.8, device=device)
    zmin = -res.tip[0, :, 2].min()
    assert abs(zmin / (2 * static_sag(model)) - 1) < 0.06, (zmin, static_sag(model))


def test_rigid_arm_stays_in_plane(device):
    res = two_link.run("RR", 1, dt=1e-2, t_end=1.0, device=device)
    assert np.abs(res.tip[0, :, 2]).max() < 1e-12


def test_two_link_command_output_contract(tmp_path, device):
    out, png = tmp_path / "run.npz", tmp_path / "tip.png"
    rc = main(["two-link", "--model", "RF", "--elements", "2", "--dt", "0.05", "--t-end", "0.5", "--batch", "2",
               "--out", str(out), "--plot", str(png), "--quiet", "--device", device])
    assert rc == 0
    d = np.load(out)
    assert d["t"].shape == (11,) and d["tip"].shape == (2, 11, 3) and d["q"].shape == (2, 11, 2)
    np.testing.assert_allclose(d["tip"][:, 0], [[3.0, 0, 0]] * 2, atol=1e-12)  # metres, inertial frame
    np.testing.assert_allclose(d["q"][0, :, 0], d["t"] - np.sin(d["t"]), atol=1e-12)
    np.testing.assert_allclose(d["tip"][0], d["tip"][1], atol=0)
    assert png.stat().st_size > 10_000
    assert str(d["label"]) == "RF2" and float(d["dt"]) == 0.05 and float(d["rho_inf"]) == 0.5
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]  # written whole, no temporary left


def test_label_with_count_equals_model_and_elements(tmp_path, device):
    args = ["two-link", "--dt", "0.05", "--t-end", "0.3", "--quiet", "--device", device]
    assert main(args + ["--model", "FR3", "--out", str(tmp_path / "a.npz")]) == 0
    assert main(args + ["--model", "FR", "--elements", "3", "--out", str(tmp_path / "b.npz")]) == 0
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    assert str(a["label"]) == str(b["label"]) == "FR3"
    np.testing.assert_array_equal(a["tip"], b["tip"])
    assert main(args + ["--model", "FR3", "--elements", "3"]) == 0  # both given and agreeing


def test_label_and_elements_that_disagree_are_one_line_error(capsys):
    assert main(["two-link", "--model", "RF5", "--elements", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'RF5' says 5" in err and "--elements says 3" in err
    with pytest.raises(InputError):
        two_link.model_label("RR", 4)  # no flexible link to split


def test_recorded_drive_angle_is_the_drive_law_of_both_drives(device):
    for drive, kind, params in (("rest-to-rest", DriveKind.REST_TO_REST, (0, 2 * np.pi, 2 * np.pi, 0)),
                                ("constant", DriveKind.CONSTANT_VELOCITY, (0, 0, 1.0, 0))):
        res = two_link.run("RR", dt=0.1, t_end=1.0, drive=drive, device=device)
        np.testing.assert_array_equal(res.q[0, :, 0], drive_law(kind, params, res.t)[0])
    np.testing.assert_allclose(res.q[0, :, 0], res.t, atol=1e-15)  # constant: q1 = t


def test_study_writes_table_and_figure(tmp_path, capsys, device):
    rc = main(["two-link", "--study", "--steps", "0.1,0.01", "--out-dir", str(tmp_path), "--quiet",
               "--device", device])
    assert rc == 0
    table = (tmp_path / "two_link_table.md").read_text()
    for lab in ("RR", "RF", "FR", "FF", "FF2", "FF5", "FF10"):
        assert f"| 0.1 | {lab} |" in table
    assert "failed" not in table  # every model completes h = 0.1 with the default rho_inf
    assert (tmp_path / "two_link_tip.png").stat().st_size > 10_000
    assert "14.26" in capsys.readouterr().out
    names = sorted(p.name for p in tmp_path.glob("*.npz"))
    assert names == sorted(f"two_link_{lab}_h{h}.npz" for lab in ("RR", "RF", "FR", "FF", "FF2", "FF5", "FF10")
                           for h in ("0.1", "0.01"))


def test_bad_cli_input_is_a_clear_error(capsys):
    assert main(["two-link", "--dt", "-1"]) == 2
    assert "--dt: expected a positive number [s], got -1" in capsys.readouterr().err


def test_unavailable_device_is_a_clear_error(capsys):
    assert main(["two-link", "--device", "cuda:7", "--quiet"]) == 2
    assert "--device 'cuda:7' is not available on this machine" in capsys.readouterr().err
