"""Shared inputs of the scene-file tests: the example scenes and URDF, and a plain stepping loop."""
from pathlib import Path

from flexwarp.solver import GeneralizedAlpha, SolverOptions

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "examples" / "scenes"
EXAMPLES = sorted(SCENES.glob("*.toml"))
URDF = ROOT / "examples" / "urdf" / "two_link.urdf"
TWO_LINK = (SCENES / "two_link.toml").read_text()


def run_builder(b, dt, steps, device="cpu"):
    """Node poses of instance 0 after `steps` steps of a builder (generalized-alpha, rho_inf 0.5)."""
    model, state = b.finalize(device=device)
    sim = GeneralizedAlpha(model, SolverOptions(dt=dt, rho_inf=0.5))
    sim.initialize(state)
    for _ in range(steps):
        sim.step(state)
    return state.pose.numpy()[0]


def line_of(text, needle):
    """1-based line of the first line of `text` containing `needle`."""
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)
