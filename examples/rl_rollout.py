"""Batched RL-style rollouts of the flexible two-link arm (flexwarp.envs.TwoLinkEnv) with torch.

1. A scripted policy (inverse kinematics of the rigid arm -> joint position targets) rolled out in
   `--num-envs` environments at once; prints environment steps per second.
2. A short REINFORCE (policy-gradient) loop in plain torch: a Gaussian MLP policy over joint position
   targets, trained on batched episodes; prints the average episode return per iteration.

    python examples/rl_rollout.py                   # defaults: 128 envs, about 2 minutes on 2 CPU cores
    python examples/rl_rollout.py --num-envs 1024   # the issue's batch size (about 9 minutes on 2 cores)
    python examples/rl_rollout.py --quick           # toy size (8 envs, 1 element/link, 2 iterations): seconds

Each environment step is `--substeps` solver steps of `--dt` seconds (defaults 2 x 0.02 s); the reward is
minus the tip-target distance minus 5 x the tip deflection (the deflection includes the static sag under gravity).
"""
from __future__ import annotations

import argparse
import math
import time

import torch

from flexwarp.envs import TwoLinkEnv


def ik_targets(target: torch.Tensor, l1: float, l2: float) -> torch.Tensor:
    """Joint angles (B, 2) of the rigid arm that put its tip at the target's (x, y) (elbow-down solution)."""
    x, y = target[:, 0], target[:, 1]
    r2 = (x * x + y * y).clamp(1e-9, (l1 + l2) ** 2)
    c2 = ((r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)).clamp(-1.0, 1.0)
    q2 = torch.acos(c2)
    q1 = torch.atan2(y, x) - torch.atan2(l2 * torch.sin(q2), l1 + l2 * c2)
    return torch.stack([torch.remainder(q1 + math.pi, 2 * math.pi) - math.pi, q2], dim=1)


def scripted_rollout(env: TwoLinkEnv, steps: int, l1: float, l2: float):
    obs, _ = env.reset(seed=0)
    tsl = env.obs_slices["target"]
    t0 = time.perf_counter()
    for _ in range(steps):
        action = ik_targets(obs[:, tsl].double(), l1, l2)
        obs, rew, term, trunc, info = env.step(action)
    wall = time.perf_counter() - t0
    return wall, info, rew


class Policy(torch.nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, act_scale: torch.Tensor, hidden: int = 64):
        super().__init__()
        self.net = torch.nn.Sequential(torch.nn.Linear(obs_dim, hidden), torch.nn.Tanh(),
                                       torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
                                       torch.nn.Linear(hidden, act_dim))
        self.log_std = torch.nn.Parameter(torch.full((act_dim,), math.log(0.4)))
        self.register_buffer("act_scale", act_scale.float())

    def dist(self, obs):
        mean = self.act_scale * torch.tanh(self.net(obs))
        return torch.distributions.Normal(mean, self.log_std.exp())


def features(obs: torch.Tensor, env: TwoLinkEnv) -> torch.Tensor:
    """Observation plus the target direction (cos, sin) and radius, which make pointing easy to learn."""
    tgt = obs[:, env.obs_slices["target"]]
    r = tgt[:, :2].norm(dim=1, keepdim=True).clamp_min(1e-6)
    return torch.cat([obs, tgt[:, :2] / r, r], dim=1)


def train(env: TwoLinkEnv, iters: int, episode_steps: int, hold: int, lr: float, seed: int):
    """REINFORCE with a decision every `hold` env steps (the PD-filtered arm hardly feels a single step's
    exploration noise, so actions are held); returns-to-go of the decisions, normalised across the batch."""
    torch.manual_seed(seed)
    dev = env.action_limit.device
    pol = Policy(env.obs_dim + 3, env.num_act, env.action_limit).to(dev)
    opt = torch.optim.Adam(pol.parameters(), lr=lr)
    obs, _ = env.reset(seed=seed)
    history = []
    steps = 0
    t0 = time.perf_counter()
    for it in range(iters):
        logps, rewards, ep_returns = [], [], []
        for k in range(episode_steps):
            if k % hold == 0:
                d = pol.dist(features(obs, env))
                action = d.sample()
                logps.append(d.log_prob(action).sum(dim=1))
                rewards.append(torch.zeros(env.num_envs, device=dev))
            obs, rew, term, trunc, info = env.step(action)
            rewards[-1] += rew
            steps += env.num_envs
            if "episode" in info:
                ep_returns.append(info["episode"]["r"][info["_episode"]])
        rew = torch.stack(rewards)  # (decisions, B)
        g = rew.flip(0).cumsum(0).flip(0)  # returns-to-go
        adv = (g - g.mean(dim=1, keepdim=True)) / (g.std(dim=1, keepdim=True) + 1e-8)
        loss = -(torch.stack(logps) * adv).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        avg = torch.cat(ep_returns).mean().item() if ep_returns else rew.sum(0).mean().item()
        history.append(avg)
        print(f"  iter {it:3d}  average return {avg:9.3f}  final distance {info['distance'].mean():.3f} m  "
              f"std {pol.log_std.exp().mean():.3f}  failures {int(info['_failure'].sum())}  "
              f"[{steps / (time.perf_counter() - t0):7.1f} env-steps/s]")
    return history, steps, time.perf_counter() - t0


# --quick: a toy size that runs in seconds on a CPU (the example's smoke test)
QUICK = dict(num_envs=8, elements=1, rollout_steps=10, episode_steps=10, iters=2, hold=5)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=_HelpFormatter)
    p.add_argument("--num-envs", type=int, default=128, help="environments stepped as one batch")
    p.add_argument("--model", default="FF", choices=["RR", "RF", "FR", "FF"], help="rigid (R) / flexible (F) links")
    p.add_argument("--elements", type=int, default=2, help="beam elements per flexible link")
    p.add_argument("--device", default="cpu", help="Warp device (cpu, cuda:0)")
    p.add_argument("--dt", type=float, default=0.02, help="solver step [s]")
    p.add_argument("--substeps", type=int, default=2, help="solver steps per env step")
    p.add_argument("--rollout-steps", type=int, default=60, help="env steps of the scripted rollout")
    p.add_argument("--episode-steps", type=int, default=40, help="env steps per training episode")
    p.add_argument("--iters", type=int, default=25, help="policy-gradient iterations")
    p.add_argument("--lr", type=float, default=2e-2, help="Adam learning rate")
    p.add_argument("--hold", type=int, default=10, help="env steps each sampled action is held")
    p.add_argument("--seed", type=int, default=0, help="seed of the envs and of the policy")
    p.add_argument("--quick", action="store_true",
                   help="toy size: " + ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in QUICK.items()))
    args = p.parse_args(argv)
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    return args


def main(argv=None):
    args = parse_args(argv)

    l1 = l2 = 1.5
    common = dict(model=args.model, elements=args.elements, device=args.device, control="position", dt=args.dt,
                  substeps=args.substeps, init_noise=0.3, seed=args.seed)
    t0 = time.perf_counter()
    env = TwoLinkEnv(args.num_envs, max_episode_steps=args.rollout_steps, **common)
    print(f"{args.num_envs} x two-link {args.model} ({args.elements} elements/link), position control, "
          f"{args.substeps} x {args.dt} s solver steps per env step; set up in {time.perf_counter() - t0:.2f} s")

    print("scripted policy (rigid-arm inverse kinematics):")
    wall, info, rew = scripted_rollout(env, args.rollout_steps, l1, l2)
    n = args.num_envs * args.rollout_steps
    print(f"  {n} env steps in {wall:.2f} s: {n / wall:.1f} env-steps/s, "
          f"{n * args.substeps / wall:.1f} solver steps/s; final distance {info['distance'].mean():.3f} m, "
          f"mean deflection {info['deflection'].mean():.4f} m, failures {int(info['_failure'].sum())}")

    print(f"REINFORCE, {args.iters} iterations of {args.episode_steps}-step episodes:")
    env = TwoLinkEnv(args.num_envs, max_episode_steps=args.episode_steps, **common)
    history, steps, wall = train(env, args.iters, args.episode_steps, args.hold, args.lr, args.seed)
    k = max(1, len(history) // 4)
    first, last = sum(history[:k]) / k, sum(history[-k:]) / k
    print(f"  average return: first {k} iterations {first:.3f} -> last {k} {last:.3f} "
          f"({'improved' if last > first else 'NOT improved'}); {steps / wall:.1f} env-steps/s over training")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
