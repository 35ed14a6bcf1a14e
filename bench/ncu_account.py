"""Bytes moved and floating-point operations per instance-step of every kernel, from Nsight Compute counters.

Runs bench/profile_step.py under `ncu --profile-from-start off` (the profiled steps are bracketed with
cuProfilerStart/Stop, so compile, initialisation and the first step are not counted), reads DRAM bytes, L2 bytes,
FP64 instruction counts and kernel time per launch, and sums them per kernel over the profiled steps. FLOP = 2 DFMA +
DADD + DMUL (thread-level, predicated-on). Peaks (H100 SXM 80GB HBM3): DRAM 3.35 TB/s, FP64 (non-tensor) 33.5
TFLOP/s; the fractions are per kernel over its own (replayed, serialised) time. --clock-control none keeps the
boost clock the timings elsewhere ran at.

  python bench/ncu_account.py --model FF10 --batch 16384 --dt 1e-3 --steps 1
"""
from __future__ import annotations

import argparse
import collections
import csv
import io
import os
import subprocess
import sys
import time

METRICS = {
    "gpu__time_duration.sum": "time",
    "dram__bytes_read.sum": "dram_rd",
    "dram__bytes_write.sum": "dram_wr",
    "lts__t_bytes.sum": "l2",
    "sm__sass_thread_inst_executed_op_dfma_pred_on.sum": "dfma",
    "sm__sass_thread_inst_executed_op_dadd_pred_on.sum": "dadd",
    "sm__sass_thread_inst_executed_op_dmul_pred_on.sum": "dmul",
    "launch__registers_per_thread": "regs",
}
UNIT = {"byte": 1, "Kbyte": 1e3, "Mbyte": 1e6, "Gbyte": 1e9, "nsecond": 1e-9, "usecond": 1e-6, "msecond": 1e-3,
        "second": 1, "ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1, "inst": 1, "register/thread": 1, "": 1}
PEAK_BW, PEAK_FP64 = 3.35e12, 33.5e12
HERE = os.path.dirname(os.path.abspath(__file__))


def parse(text):
    """{kernel: {quantity: sum over launches}, launches} from ncu --csv --page raw-less output."""
    start = text.find('"ID"')
    rows = csv.DictReader(io.StringIO(text[start:]))
    per = collections.defaultdict(lambda: collections.defaultdict(float))
    seen = collections.defaultdict(set)
    for r in rows:
        name = r["Kernel Name"].split("(")[0]
        q = METRICS.get(r["Metric Name"])
        if q is None:
            continue
        if r["Metric Unit"] not in UNIT:  # a unit read as 1 would scale the whole table silently
            raise ValueError(f"ncu log: metric {r['Metric Name']} has unit {r['Metric Unit']!r}, not one of "
                             f"{sorted(UNIT)}")
        v = float(r["Metric Value"].replace(",", "")) * UNIT[r["Metric Unit"]]
        if q == "regs":
            per[name][q] = v
        else:
            per[name][q] += v
        seen[name].add(r["ID"])
    for k in per:
        per[k]["launches"] = len(seen[k])
    return per


def table(per, batch, steps):
    n = batch * steps
    lines = ["| kernel | launches/step | regs | time/step [us] | DRAM bytes / inst-step | L2 bytes / inst-step | "
             "FP64 FLOP / inst-step | FLOP/DRAM byte | DRAM BW [TB/s] (% of 3.35) | FP64 [TFLOP/s] (% of 33.5) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    tot = collections.defaultdict(float)
    for k, d in sorted(per.items(), key=lambda kv: -kv[1]["time"]):
        dram = d["dram_rd"] + d["dram_wr"]
        flop = 2 * d["dfma"] + d["dadd"] + d["dmul"]
        for q, v in (("time", d["time"]), ("dram", dram), ("l2", d["l2"]), ("flop", flop)):
            tot[q] += v
        bw, fl = dram / d["time"], flop / d["time"]
        lines.append(f"| {k} | {d['launches'] / steps:.1f} | {d['regs']:.0f} | {d['time'] / steps * 1e6:.1f} | "
                     f"{dram / n:.4g} | {d['l2'] / n:.4g} | {flop / n:.4g} | {flop / max(dram, 1):.2f} | "
                     f"{bw / 1e12:.2f} ({100 * bw / PEAK_BW:.0f} %) | {fl / 1e12:.2f} ({100 * fl / PEAK_FP64:.0f} %) |")
    bw, fl = tot["dram"] / tot["time"], tot["flop"] / tot["time"]
    lines.append(f"| **all** | | | {tot['time'] / steps * 1e6:.1f} | {tot['dram'] / n:.4g} | {tot['l2'] / n:.4g} | "
                 f"{tot['flop'] / n:.4g} | {tot['flop'] / max(tot['dram'], 1):.2f} | {bw / 1e12:.2f} "
                 f"({100 * bw / PEAK_BW:.0f} %) | {fl / 1e12:.2f} ({100 * fl / PEAK_FP64:.0f} %) |")
    return "\n".join(lines), tot


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="FF10")
    p.add_argument("--batch", type=int, default=16384)
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--steps", type=int, default=1)
    p.add_argument("--inertia", default="lumped")
    p.add_argument("--ncu", default="ncu")
    p.add_argument("--out", default=os.path.join(HERE, "out", "ncu_account.md"))
    p.add_argument("--from-csv", help="re-render the table of an earlier run's ncu CSV log (no profiling)")
    a = p.parse_args(argv)
    log = a.from_csv or a.out + ".csv"
    cmd = [a.ncu, "--csv", "--profile-from-start", "off", "--clock-control", "none", "--print-units", "base",
           "--log-file", log, "--metrics", ",".join(METRICS), sys.executable, os.path.join(HERE, "profile_step.py"),
           "--device", "cuda:0", "--model", a.model, "--batch", str(a.batch), "--dt", str(a.dt),
           "--steps", str(a.steps),
           "--inertia", a.inertia, "--ncu-range", "--out", a.out + ".profile.md"]
    t0 = time.perf_counter()
    if not a.from_csv:
        subprocess.run(cmd, check=True)
    try:
        per = parse(open(log).read())
    except (OSError, ValueError) as e:
        print(f"ncu_account: {log}: {e}", file=sys.stderr)
        return 2
    body, tot = table(per, a.batch, a.steps)
    from flexwarp.provenance import git_commit

    head = (f"### ncu_account: {a.model} ({a.inertia}) batch {a.batch}, h = {a.dt:g} s, {a.steps} profiled step(s), "
            f"commit {git_commit()}, {time.strftime('%Y-%m-%d')} (ncu run {time.perf_counter() - t0:.0f} s)\n\n"
            "Per kernel, summed over its launches in the profiled steps (eager, serialised launches under ncu's "
            "replay); per inst-step = divided by batch x steps.\n\n")
    text = head + body + "\n"
    print(text)
    from flexwarp.io.atomic import write_text

    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    write_text(a.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
