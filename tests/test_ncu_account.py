"""bench/ncu_account.py reads Nsight Compute's CSV with its units (the time column was once 1e9 too large because
"ns" was not known) and refuses a unit it does not know instead of reading it as 1 (run on a saved log, --from-csv)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "bench" / "ncu_account.py"
HEAD = ('"ID","Process ID","Process Name","Host Name","Kernel Name","Context","Stream","Block Size","Grid Size",'
        '"Device","CC","Section Name","Metric Name","Metric Unit","Metric Value"\n')


def row(i, kernel, metric, unit, value):
    fields = [i, 1, "py", "h", f"{kernel}(int)", 1, 7, "(256,1,1)", "(64,1,1)", 0, "9.0", "m", metric, unit, value]
    return ",".join(f'"{f}"' for f in fields) + "\n"


def render(tmp_path, rows):
    log, out = tmp_path / "log.csv", tmp_path / "out.md"
    log.write_text("==PROF== noise\n" + HEAD + "".join(rows))
    r = subprocess.run([sys.executable, str(SCRIPT), "--from-csv", str(log), "--batch", "10", "--steps", "1",
                        "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    return r, out


def test_units_scale_and_sum_over_launches(tmp_path):
    r, out = render(tmp_path, [
        row(0, "k", "gpu__time_duration.sum", "ns", "1,500"), row(0, "k", "dram__bytes_read.sum", "Kbyte", "2"),
        row(1, "k", "gpu__time_duration.sum", "usecond", "2.5"), row(1, "k", "dram__bytes_read.sum", "byte", "500"),
        row(1, "k", "launch__registers_per_thread", "register/thread", "96"),
        row(1, "k", "sm__sass_thread_inst_executed_op_dfma_pred_on.sum", "inst", "10"),
    ])
    assert r.returncode == 0, r.stderr[-2000:]
    line = next(ln for ln in out.read_text().splitlines() if ln.startswith("| k |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    # launches per step, registers, time per step [us] (1.5 + 2.5), DRAM bytes per instance-step (2500 / 10),
    # FP64 FLOP per instance-step (2 x 10 DFMA / 10)
    assert cells[1:6] == ["2.0", "96", "4.0", "250", "0"] and cells[6] == "2"


def test_unknown_unit_is_refused_in_one_line(tmp_path):
    r, _ = render(tmp_path, [row(0, "k", "gpu__time_duration.sum", "fortnight", "1")])
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "unit 'fortnight'" in r.stderr and len(r.stderr.strip().splitlines()) == 1
