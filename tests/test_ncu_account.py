"""bench/ncu_account.py reads Nsight Compute's CSV with its units (the time column was once 1e9 too large because
"ns" was not known) and refuses a unit it does not know instead of reading it as 1."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import ncu_account  # noqa: E402

HEAD = '"ID","Process ID","Process Name","Host Name","Kernel Name","Context","Stream","Block Size","Grid Size",' \
       '"Device","CC","Section Name","Metric Name","Metric Unit","Metric Value"\n'


def row(i, kernel, metric, unit, value):
    fields = [i, 1, "py", "h", f"{kernel}(int)", 1, 7, "(256,1,1)", "(64,1,1)", 0, "9.0", "m", metric, unit, value]
    return ",".join(f'"{f}"' for f in fields) + "\n"


def test_units_scale_and_sum_over_launches():
    text = "==PROF== noise\n" + HEAD + "".join([
        row(0, "k", "gpu__time_duration.sum", "ns", "1,500"), row(0, "k", "dram__bytes_read.sum", "Kbyte", "2"),
        row(1, "k", "gpu__time_duration.sum", "usecond", "2.5"), row(1, "k", "dram__bytes_read.sum", "byte", "500"),
        row(1, "k", "launch__registers_per_thread", "register/thread", "96"),
        row(1, "k", "sm__sass_thread_inst_executed_op_dfma_pred_on.sum", "inst", "10"),
    ])
    per = ncu_account.parse(text)["k"]
    assert per["time"] == pytest.approx(1.5e-6 + 2.5e-6, rel=1e-12)
    assert per["dram_rd"] == pytest.approx(2500.0) and per["regs"] == 96 and per["launches"] == 2
    body, tot = ncu_account.table({"k": per | {"dram_wr": 0.0, "l2": 0.0, "dadd": 0.0, "dmul": 0.0}}, batch=10,
                                  steps=1)
    assert "| 4.0 |" in body  # time per step in us


def test_unknown_unit_is_refused():
    text = HEAD + row(0, "k", "gpu__time_duration.sum", "fortnight", "1")
    with pytest.raises(ValueError, match="unit 'fortnight'"):
        ncu_account.parse(text)
