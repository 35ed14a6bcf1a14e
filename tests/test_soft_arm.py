"""The soft arm (flexwarp.scenes.soft_arm) and SoftArmEnv (flexwarp.envs.soft_arm_env).

Physics against independent solutions: the static sag of the tapered arm under gravity against a planar
Reissner-beam boundary-value problem shot with scipy (same piecewise-constant sections, extensible and
shearable), with its convergence in the element count; a tendon-bent uniform arm against the constant-curvature
arc (kappa = T r / EI, axial strain -T / EA); the tapered arm's converging tendon route against the planar
Cosserat-rod tendon statics (Rucker-Webster in the plane) at order 2; a rest curvature against the arc of that
curvature; an obstacle that holds the arm off. The env: API
shapes, action clipping, reset masks, autoreset, the moving target of Elastica-RL case 1, bad input.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from flexwarp.actuation import set_strain_input, set_tendon_tension
from flexwarp.errors import InputError
from flexwarp.scenes.soft_arm import SoftArmSpec, arm_mass, arm_radii, rod_section, soft_arm, tip_position
from flexwarp.solver import solve_static

G = 9.81


def reissner_sag(spec: SoftArmSpec):
    """Planar Reissner beam (arm along +y, gravity -z) clamped at s = 0, free at s = L, sections piecewise constant
    per element as in soft_arm, extensible and shearable: y, z, theta, N_y, N_z, M along s, integrated element by
    element with solve_ivp and shot on the base moment M(0) until M(L) = 0 (N(0) is the weight). Tip (y, z)."""
    r_elem, _ = arm_radii(spec)
    ne, le = spec.elements, spec.length / spec.elements
    gmod = spec.E / (2 * (1 + spec.poisson))

    def rhs_of(a, i):
        def rhs(s, x):
            _, _, th, ny, nz, m = x
            c, sn = math.cos(th), math.sin(th)
            n1, n2 = ny * c + nz * sn, -ny * sn + nz * c  # axial and shear force in the section frame
            eps, gam = n1 / (spec.E * a), n2 / (spec.shear_coefficient * gmod * a)
            dy, dz = (1 + eps) * c - gam * sn, (1 + eps) * sn + gam * c
            return [dy, dz, m / (spec.E * i), 0.0, spec.rho * a * G, -(dy * nz - dz * ny)]
        return rhs

    rhs = [rhs_of(math.pi * r * r, math.pi * r**4 / 4) for r in r_elem]
    weight = sum(spec.rho * math.pi * r * r * le * G for r in r_elem)

    def shoot(m0):
        x = np.array([0.0, 0.0, 0.0, 0.0, -weight, m0])
        for e in range(ne):
            x = solve_ivp(rhs[e], (e * le, (e + 1) * le), x, rtol=1e-12, atol=1e-14, method="DOP853").y[:, -1]
        return x

    m_lin = weight * spec.length / 2
    m0 = brentq(lambda m: shoot(m)[5], -1.5 * m_lin, -0.2 * m_lin, xtol=1e-13)  # the arm bends down: M(0) < 0
    return shoot(m0)[:2]


@pytest.mark.parametrize("tip_radius", [0.05, 0.025])
def test_static_sag_against_reissner_bvp(tip_radius, device):
    """Tip of the arm hanging horizontally under gravity (sag ~0.19 m of 1 m for case 1's arm: geometrically
    nonlinear) within 0.1 mm of the BVP at 20 elements, converging at second order in the element count."""
    errs = []
    for ne in (10, 20):
        spec = SoftArmSpec(elements=ne, tip_radius=tip_radius, gravity=(0.0, 0.0, -G), actuation="none")
        ref = reissner_sag(spec)
        b, h = soft_arm(spec)
        m, s = b.finalize(1, device)
        solve_static(m, s, load_steps=4)
        tip = tip_position(s, h)[0]
        assert abs(tip[0]) < 1e-12
        errs.append(np.linalg.norm(tip[1:] - ref))
    assert ref[1] < -0.05  # a real sag
    assert errs[1] < 1e-4 and errs[1] < 0.3 * errs[0], errs  # second order in the element length (lumped loads)


def test_sections_are_pyelastica_sections():
    """Stiffness and mass per length of one element equal PyElastica's CosseratRod data (factory_function.py):
    shear 27/28 G A, G = E / (2 (1 + 0.5)), bending E pi r^4 / 4, torsion G pi r^4 / 2."""
    spec = SoftArmSpec()
    r = 0.05
    sec = rod_section(r, spec)
    a, i = math.pi * r * r, math.pi * r**4 / 4
    g = spec.E / 3
    k = np.diag(sec.stiffness(None))
    np.testing.assert_allclose(k, [spec.E * a, 27 / 28 * g * a, 27 / 28 * g * a, g * 2 * i, spec.E * i, spec.E * i])
    np.testing.assert_allclose(np.diag(sec.mass(None)), spec.rho * np.array([a, a, a, 2 * i, i, i]))
    assert arm_mass(spec) == pytest.approx(spec.rho * a * spec.length)


def test_tapered_arm_topology():
    b, h = soft_arm(SoftArmSpec(tip_radius=0.02, elements=8, actuation="none"))
    assert h.beam.nodes == list(range(9)) and h.beam.elements == list(range(8)) and h.tip_node == 8
    ks = [e.stiffness[4, 4] for e in b.elements]
    assert all(k1 > k2 for k1, k2 in zip(ks, ks[1:]))  # bending stiffness decreases toward the tip
    np.testing.assert_allclose(b.node_pose[8][:3, 3], [0, 1, 0], atol=1e-15)


@pytest.mark.parametrize("field,value", [("length", 0.0), ("tip_radius", -1.0), ("elements", 0), ("poisson", 0.7),
                                         ("actuation", "muscle"), ("tendon_offset", 1.2), ("E", float("nan"))])
def test_bad_spec(field, value):
    with pytest.raises(InputError, match=field):
        soft_arm(SoftArmSpec(**{field: value}))


# ---------------------------------------------------------------------------------------------------------------
# actuation of the scene: tendons and rest curvature against the constant-curvature arc
def _arc_tip(phi, arc_length, side):
    """Tip of a planar arc from the origin along +y, turning by phi toward the unit vector `side`."""
    r = arc_length / phi
    return np.array([0.0, math.sin(phi) * r, 0.0]) + (1 - math.cos(phi)) * r * np.asarray(side, float)


@pytest.mark.parametrize("which", [0, 1, 2, 3])
def test_tendon_bends_the_arm_into_the_arc(which, device):
    """One of the four tendons at tension T in the weightless uniform arm: bending strain T r / EI and axial strain
    -T / EA, so a circular arc turning by T r L / EI of length L (1 - T / EA) toward the tendon's side (local y,
    z, -y, -z = world -x, +z, +x, -z), exact at any element count (here 5); tip within 1e-9 m."""
    spec = SoftArmSpec(elements=5)
    b, h = soft_arm(spec)
    m, s = b.finalize(1, device)
    tension = 1200.0
    t = np.zeros(4)
    t[which] = tension
    set_tendon_tension(m, s, t)
    solve_static(m, s, load_steps=4)
    a = math.pi * spec.base_radius**2
    ei, ea, r = spec.E * a * a / (4 * math.pi), spec.E * a, spec.tendon_offset * spec.base_radius
    side = [(-1, 0, 0), (0, 0, 1), (1, 0, 0), (0, 0, -1)][which]
    expected = _arc_tip(tension * r * spec.length / ei, spec.length * (1 - tension / ea), side)
    np.testing.assert_allclose(tip_position(s, h)[0], expected, atol=1e-9)


def tapered_tendon_tip(spec: SoftArmSpec, tension: float):
    """Tip (x, y) in the section frame of the base (x along the arm) of the weightless arm bent by tendon 0 (offset
    rho(s) = tendon_offset r(s) along local y, linear in s), sections piecewise constant per element: the planar
    Cosserat rod with a frictionless tendon ending at the tip (Rucker and Webster 2011 reduced to the plane). The
    distal part is free of other loads, so at every s: n = -T t, m = -r x T t with t the tendon's unit tangent
    (body frame, along u x r + r' + v); n = (EA eps, k G A gam), m = EI kappa; solved for (eps, gam, kappa)
    pointwise and integrated element by element with solve_ivp."""
    r_elem, _ = arm_radii(spec)
    le, length = spec.length / spec.elements, spec.length
    gmod = spec.E / (2 * (1 + spec.poisson))
    rho0 = spec.tendon_offset * spec.base_radius
    drho = spec.tendon_offset * (spec.tip_radius - spec.base_radius) / length

    def strains(s, a, i):
        rho, eps, gam, kap = rho0 + drho * s, 0.0, 0.0, 0.0
        for _ in range(100):  # fixed point: the tendon's direction depends weakly on the strains
            px, py = 1 + eps - kap * rho, drho + gam
            nrm = math.hypot(px, py)
            new = (-tension * px / nrm / (spec.E * a), -tension * py / nrm / (spec.shear_coefficient * gmod * a),
                   rho * tension * px / nrm / (spec.E * i))
            if max(abs(new[0] - eps), abs(new[1] - gam), abs(new[2] - kap)) < 1e-15:
                break
            eps, gam, kap = new
        return eps, gam, kap

    x = np.zeros(3)  # x, y, section angle
    for e, r in enumerate(r_elem):
        a = math.pi * r * r
        i = a * a / (4 * math.pi)

        def rhs(s, y, a=a, i=i):
            eps, gam, kap = strains(s, a, i)
            c, sn = math.cos(y[2]), math.sin(y[2])
            return [(1 + eps) * c - gam * sn, (1 + eps) * sn + gam * c, kap]

        x = solve_ivp(rhs, (e * le, (e + 1) * le), x, rtol=1e-12, atol=1e-14, method="DOP853").y[:, -1]
    return x[:2]


def test_tapered_tendon_arm_against_planar_cosserat_tendon_model(device):
    """Tapered arm (radius 0.05 -> 0.025 m, eyelets at 0.8 r: a converging route) bent by tendon 0 at 600 N,
    against the planar Cosserat-rod tendon statics (tapered_tendon_tip) of the same piecewise-constant arm: the
    tip converges at order 2 (0.92 -> 0.22 mm from 10 to 20 elements); the uniform arm matches it to 1e-12 m."""
    errs = []
    for tip_radius, ne in ((0.05, 5), (0.025, 10), (0.025, 20)):
        spec = SoftArmSpec(elements=ne, tip_radius=tip_radius)
        b, h = soft_arm(spec)
        m, s = b.finalize(1, device)
        set_tendon_tension(m, s, [600.0, 0.0, 0.0, 0.0])
        solve_static(m, s, load_steps=4)
        tip = tip_position(s, h)[0]  # section frame of the base: local x = world +y, local y = world -x
        assert abs(tip[2]) < 1e-12
        errs.append(np.linalg.norm(np.array([tip[1], -tip[0]]) - tapered_tendon_tip(spec, 600.0)))
    assert errs[0] < 1e-12
    assert errs[2] < 3e-4 and errs[2] < 0.3 * errs[1], errs


def test_rest_curvature_segments_give_the_arc(device):
    """Equal rest curvatures kappa_z = k0 on both segments (kappa_y = 0): an arc of curvature k0 toward local y
    (world -x); kappa_y = k0 alone: toward local -z (world -z). Exact (1e-12 m)."""
    spec = SoftArmSpec(elements=6, actuation="curvature", segments=2)
    b, h = soft_arm(spec)
    assert [c.elements for c in h.curvature] == [(0, 1, 2), (3, 4, 5)]
    m, s = b.finalize(2, device)
    k0 = 1.2
    set_strain_input(m, s, [[0.0, k0, 0.0, k0], [k0, 0.0, k0, 0.0]])
    solve_static(m, s, load_steps=2)
    tips = tip_position(s, h)
    np.testing.assert_allclose(tips[0], _arc_tip(k0, 1.0, (-1, 0, 0)), atol=1e-12)
    np.testing.assert_allclose(tips[1], _arc_tip(k0, 1.0, (0, 0, -1)), atol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# SoftArmEnv
torch = pytest.importorskip("torch")
gymnasium = pytest.importorskip("gymnasium")


def _env(n=3, **kw):
    from flexwarp.envs import SoftArmEnv

    kw.setdefault("spec", {"elements": 6})
    return SoftArmEnv(n, seed=0, **kw)


def test_env_api_and_clipping(device):
    env = _env(3, device=device)
    assert isinstance(env, gymnasium.vector.VectorEnv)
    obs, info = env.reset(seed=3)
    assert obs.shape == (3, env.obs_dim) == (3, 3 * 7 + 9) and env.action_space.shape == (3, 4)
    assert env.single_observation_space.contains(obs[0].cpu().numpy())
    a = torch.tensor([[-5.0, 100.0, 1e6, float("nan")]] * 3, dtype=torch.float64)
    obs, rew, term, trunc, info = env.step(a)
    np.testing.assert_allclose(env.applied_action.cpu().numpy(), [[0.0, 100.0, 1875.0, 0.0]] * 3)
    assert rew.shape == term.shape == trunc.shape == (3,) and not bool(trunc.any())
    d = torch.linalg.vector_norm(env.tip - env.target.position, dim=1)
    expected = -d * d + 0.5 * (d <= 0.1) + 1.5 * (d <= 0.05)  # case 1's reward
    np.testing.assert_allclose(rew.cpu().numpy(), expected.cpu().numpy(), rtol=1e-6)
    np.testing.assert_allclose(obs[:, -9:-6].cpu().numpy(), env.tip_velocity.cpu().numpy(), rtol=1e-5, atol=1e-7)
    with pytest.raises(InputError, match="shape"):
        env.step(torch.zeros((3, 3)))


def test_env_tendon_moves_tip_to_its_side(device):
    """A tension on tendon 0 (local +y = world -x) accelerates the tip toward -x; the arm starts straight."""
    env = _env(2, device=device)
    env.reset(seed=0)
    np.testing.assert_allclose(env.tip.cpu().numpy(), [[0, 1, 0]] * 2, atol=1e-14)
    for _ in range(5):
        env.step(torch.tensor([[800.0, 0, 0, 0], [0, 0, 0, 800.0]], dtype=torch.float64))
    tip = env.tip.cpu().numpy()
    assert tip[0, 0] < -0.01 and abs(tip[0, 2]) < 1e-9 and tip[1, 2] < -0.01 and abs(tip[1, 0]) < 1e-9


def test_env_reset_mask_and_autoreset(device):
    env = _env(3, device=device, actuation="curvature", segments=2, episode_time=0.03)  # 3 env steps of 0.01 s
    assert env.max_episode_steps == 3 and env.action_space.shape == (3, 4)
    env.reset(seed=1)
    act = torch.full((3, 4), 1.0, dtype=torch.float64)
    env.step(act)
    tips, targets = env.tip.clone(), env.target.position.clone()
    env.reset(options={"env_ids": [1]})
    assert torch.equal(env.tip[[0, 2]], tips[[0, 2]]) and torch.equal(env.target.position[[0, 2]], targets[[0, 2]])
    np.testing.assert_allclose(env.tip[1].cpu().numpy(), [0, 1, 0], atol=1e-14)
    assert not torch.equal(env.target.position[1], targets[1])
    with pytest.raises(InputError, match="env_ids"):
        env.reset(options={"env_ids": [5]})
    env.step(act)
    _, _, term, trunc, info = env.step(act)  # instances 0, 2 reach 3 steps; instance 1 has 2
    assert trunc.tolist() == [True, False, True] and not bool(term.any())
    assert info["_final_obs"].tolist() == [True, False, True] and info["episode"]["l"][[0, 2]].tolist() == [3, 3]
    np.testing.assert_allclose(env.tip[[0, 2]].cpu().numpy(), [[0, 1, 0]] * 2, atol=1e-14)  # reset rows are straight


def test_moving_target_of_case1():
    """Speed stays 0.5 m/s, the sphere stays in the box (its centre within radius + one step of the walls),
    directions change at every interval."""
    from flexwarp.envs.moving_target import MovingTarget

    gen = torch.Generator().manual_seed(0)
    tg = MovingTarget(64, (-0.6, 0.6, 0.3, 0.9, -0.6, 0.6), 0.5, 0.7, 0.05, "cpu", gen)
    tg.reset(torch.arange(64))
    lo, hi = torch.tensor([-0.6, 0.3, -0.6], dtype=torch.float64), torch.tensor([0.6, 0.9, 0.6], dtype=torch.float64)
    v_before = tg.velocity.clone()
    for k in range(300):
        tg.advance(0.01)
        assert torch.allclose(torch.linalg.vector_norm(tg.velocity, dim=1), torch.full((64,), 0.5, dtype=torch.float64))
        assert bool((tg.position >= lo - 0.005 - 1e-12).all() and (tg.position <= hi + 0.005 + 1e-12).all())
        if k == 68:  # 0.69 s: no new direction yet, only reflections (components keep their magnitude)
            assert torch.allclose(tg.velocity.abs(), v_before.abs())
    assert not torch.allclose(tg.velocity.abs(), v_before.abs())


def test_env_with_gravity_starts_in_static_sag(device):
    """With gravity the episodes start at the static equilibrium: tip at the Reissner-BVP sag (0.1 mm)."""
    spec = {"elements": 10, "gravity": (0.0, 0.0, -G)}
    env = _env(2, device=device, spec=spec)
    env.reset(seed=0)
    ref = reissner_sag(SoftArmSpec(**spec, actuation="none"))
    np.testing.assert_allclose(env.tip[:, 1:].cpu().numpy(), [ref, ref], atol=1e-4)


@pytest.mark.parametrize("kw,field", [({"actuation": "muscle"}, "actuation"), ({"max_tension": -1.0}, "max_tension"),
                                      ({"target_box": (0, 0, 0, 1, 0, 1)}, "target_box"),
                                      ({"spec": {"colour": 1}}, "spec"), ({"segments": 9}, "segments"),
                                      ({"target_speed": -1.0}, "target_speed"), ({"dt": 0.0}, "dt")])
def test_env_bad_input(kw, field):
    from flexwarp.envs import SoftArmEnv

    kw = {"spec": {"elements": 6}, **kw}
    with pytest.raises(InputError, match=field):
        SoftArmEnv(2, **kw)


def test_env_obstacle_holds_the_arm_off(device):
    """A sphere (radius 0.1 m) in the path of the arm bent by rest curvature: without it the arm sweeps through
    the sphere's centre region; with it (contact swept by the arm's radius 0.05 m) no node comes closer than
    R + r - 1 cm over 1.5 s, and the solver never fails."""
    centre = np.array([-0.35, 0.75, 0.0])
    a = torch.tensor([[0.0, 1.5, 0.0, 1.5]], dtype=torch.float64)
    closest = {}
    for with_obstacle in (False, True):
        obst = dict(kind="sphere", position=tuple(centre), size=0.1, damping=0.5) if with_obstacle else None
        env = _env(1, device=device, actuation="curvature", segments=2, spec={"elements": 10}, obstacle=obst)
        env.reset(seed=0)
        d = 1.0
        for _ in range(150):
            _, _, _, _, info = env.step(a)
            assert not bool(info["_failure"].any())
            nodes = env._views["pose"][0, :, :3, 3].cpu().numpy()
            d = min(d, float(np.min(np.linalg.norm(nodes - centre, axis=1))))
        closest[with_obstacle] = d
    assert closest[False] < 0.05 and closest[True] > 0.15 - 0.01, closest
    with pytest.raises(InputError, match="obstacle"):
        _env(1, obstacle={"kind": "sphere", "position": (0, 0, 0), "size": 0.1, "colour": 3})
