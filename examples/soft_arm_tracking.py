"""Soft arm tracking a moving target (flexwarp.envs.SoftArmEnv, the 3D tracking task of Elastica-RL case 1) with a
model-based controller whose gains are tuned by random search, one gain set per instance of the batch.

Controller (tendon or curvature actuation): the constant-curvature arc through the target gives the bending
curvature k = 2 a / (a^2 + b^2) toward the target's lateral direction u (a: lateral distance of the target from
the arm's axis, b: its distance along the axis); to it a PD term in task space adds kp e_lat - kd v_lat (lateral
tip error and tip velocity). The curvature vector k u is applied as rest curvature on every segment, or as the
bending moment EI k u split over the two opposite tendons of each plane (tension = moment / eyelet radius, >= 0).
Every instance tracks the same target (instance 0's), so that the batch compares gain sets; the example prints
the mean tip-target distance of the pure feed-forward (kp = kd = 0) and of the best gains found.

    python examples/soft_arm_tracking.py                      # tendons, 64 gain sets, 4 s episodes, 3 rounds
    python examples/soft_arm_tracking.py --actuation curvature
    python examples/soft_arm_tracking.py --quick              # toy size: seconds
"""
from __future__ import annotations

import argparse
import math
import time

import torch

from flexwarp.envs import SoftArmEnv


def arc_curvature(env: SoftArmEnv) -> torch.Tensor:
    """Curvature vector (B, 2) = k u in world (x, z) of the constant-curvature arc through the target."""
    p = env.target.position
    lat = torch.stack([p[:, 0], p[:, 2]], dim=1)
    a = torch.linalg.vector_norm(lat, dim=1).clamp_min(1e-9)
    k = 2 * a / (a * a + p[:, 1] ** 2)
    return (k / a).unsqueeze(1) * lat


def action_from_curvature(env: SoftArmEnv, kvec: torch.Tensor) -> torch.Tensor:
    """Actions (B, num_act) that bend the arm with curvature vector kvec (world x, z) [1/m]."""
    kx, kz = kvec[:, 0], kvec[:, 1]
    if env.actuation == "curvature":  # kappa_z bends toward local y = world -x, kappa_y toward local -z = world -z
        per_segment = torch.stack([-kz, -kx], dim=1)
        return per_segment.repeat(1, env.spec.segments)
    r = env.spec.tendon_offset * env.spec.base_radius
    a = math.pi * env.spec.base_radius**2
    ei = env.spec.E * a * a / (4 * math.pi)
    mx, mz = ei * kx / r, ei * kz / r  # tensions of the moments; tendons pull toward -x, +z, +x, -z
    return torch.stack([(-mx).clamp_min(0), mz.clamp_min(0), mx.clamp_min(0), (-mz).clamp_min(0)], dim=1)


def rollout(env: SoftArmEnv, kp: torch.Tensor, kd: torch.Tensor, steps: int, seed: int) -> torch.Tensor:
    """Mean tip-target distance (B,) over `steps` env steps with gains kp, kd (B,) [1/m^2, s/m^2]."""
    env.reset(seed=seed)
    env.target.position[:] = env.target.position[0]
    env.target.velocity[:] = env.target.velocity[0]
    total = torch.zeros(env.num_envs, dtype=torch.float64, device=env.device)
    for _ in range(steps):
        tip, vel = env.tip, env.tip_velocity
        err = env.target.position - tip
        fb = kp.unsqueeze(1) * err[:, [0, 2]] - kd.unsqueeze(1) * vel[:, [0, 2]]
        _, _, _, _, info = env.step(action_from_curvature(env, arc_curvature(env) + fb))
        env.target.position[:] = env.target.position[0]  # one target for every instance
        env.target.velocity[:] = env.target.velocity[0]
        total += info["distance"].to(torch.float64)
    return total / steps


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--actuation", choices=("tendon", "curvature"), default="tendon")
    p.add_argument("--num-envs", type=int, default=64, help="gain sets evaluated at once (the batch)")
    p.add_argument("--episode", type=float, default=4.0, help="simulated seconds per evaluation")
    p.add_argument("--rounds", type=int, default=3, help="random-search rounds")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="toy size (4 envs, 0.1 s, 1 round, 6 elements)")
    a = p.parse_args(argv)
    spec = None
    if a.quick:
        a.num_envs, a.episode, a.rounds, spec = 4, 0.1, 1, {"elements": 6}
    env = SoftArmEnv(a.num_envs, actuation=a.actuation, device=a.device, spec=spec, seed=a.seed,
                     episode_time=max(a.episode, 0.02) + 1.0)
    steps = max(1, int(round(a.episode / env.control_dt)))
    gen = torch.Generator().manual_seed(a.seed)
    zero = torch.zeros(a.num_envs, dtype=torch.float64, device=env.device)
    t0 = time.perf_counter()
    base = rollout(env, zero, zero, steps, a.seed)
    best = (float(base[0]), 0.0, 0.0)
    centre, spread = torch.tensor([2.0, 0.5], dtype=torch.float64), torch.tensor([2.0, 0.5], dtype=torch.float64)
    for r in range(a.rounds):
        g = (centre + spread * (2 * torch.rand((a.num_envs, 2), generator=gen, dtype=torch.float64) - 1)).clamp_min(0)
        g[0] = torch.tensor(best[1:], dtype=torch.float64)
        err = rollout(env, g[:, 0].to(env.device), g[:, 1].to(env.device), steps, a.seed)
        k = int(torch.argmin(err))
        if float(err[k]) < best[0]:
            best = (float(err[k]), float(g[k, 0]), float(g[k, 1]))
        centre, spread = torch.tensor(best[1:], dtype=torch.float64), 0.5 * spread
        print(f"round {r + 1}: best mean tip-target distance {best[0] * 100:.2f} cm at kp {best[1]:.3g} 1/m^2, "
              f"kd {best[2]:.3g} s/m^2")
    wall = time.perf_counter() - t0
    sim_s = (a.rounds + 1) * steps * env.control_dt * a.num_envs
    print(f"{a.actuation} actuation, {a.num_envs} instances, {a.episode:g} s episodes: feed-forward only "
          f"{float(base[0]) * 100:.2f} cm, tuned {best[0] * 100:.2f} cm mean tip-target distance; "
          f"{sim_s:.3g} simulated s in {wall:.1f} s wall ({sim_s / wall:.3g} x real time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
