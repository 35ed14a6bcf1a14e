"""Model-predictive control of the seed two-link arm (both links flexible, 1 kg tip payload) tracking a target
that moves on a circle of 0.8 m radius once in 4 s, the in-plane tip deflection bounded by 5 cm (issue 15
item 3b; docs/control.md). Plant, controllers' models and methods as in examples/mpc_payload.py; MPPI's nominal
joint targets follow the rigid inverse kinematics of the moving target (--mppi-init ik).
Writes summary.json, mpc_tracking.png, mpc_tracking.gif, scores.md.

    python examples/mpc_tracking.py [--out mpc_tracking_out] [--device cpu] [--plants 1] [--quick]
"""
import sys

from flexwarp.control.example_cli import main
from flexwarp.control.tasks import Task

if __name__ == "__main__":
    sys.exit(main("mpc_tracking", Task("tracking", center=(2.2, 0.0), radius=0.8, duration=4.0, bound=0.05,
                                       window=1.0), 1.0, doc=__doc__, mppi_init="ik"))
