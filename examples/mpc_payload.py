"""Model-predictive control of the seed two-link arm (both links flexible) carrying a 1 kg tip payload to a target
and holding it there, the in-plane tip deflection bounded by 5 cm (issue 15 item 3a; docs/control.md).

Plant: FF with 10 elements per link at h = 1e-3 s. Controllers' model: FF2 at h = 1e-2 s with payload and joint
damping 20 % too high (mppi, adjoint_mpc, open_loop), or the plant's own mesh at h = 1e-2 s (mppi_exact).
Methods: MPPI (joint targets of a PD law), adjoint-gradient MPC (joint torques), joint-space PD, open-loop
trajectory optimised on the cheap model. Writes summary.json, mpc_payload.png, mpc_payload.gif, scores.md.

    python examples/mpc_payload.py [--out mpc_payload_out] [--device cpu] [--plants 1] [--quick]
"""
import sys

from flexwarp.control.example_cli import main
from flexwarp.control.tasks import Task

if __name__ == "__main__":
    sys.exit(main("mpc_payload", Task("payload", goal=(0.8, 2.2), duration=4.0, bound=0.05, window=1.0), 1.0,
                  doc=__doc__))
