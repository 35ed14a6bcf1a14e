"""Every file written whole (issue 17 item 3): writer processes killed (SIGKILL) at random points leave every file
under its final name readable (npz, csv, json, png), and the next run removes the temporary files they left."""
import json
import os
import random
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from flexwarp import cli
from flexwarp.io import atomic

ROOT = Path(__file__).resolve().parents[1]

WRITER = r"""
import importlib.util, json, sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
# flexwarp/io/atomic.py itself, loaded without the package (whose import initializes Warp: seconds per writer)
spec = importlib.util.spec_from_file_location("atomic", sys.argv[3])
atomic = importlib.util.module_from_spec(spec)
spec.loader.exec_module(atomic)

out = sys.argv[1]
rng = np.random.default_rng(int(sys.argv[2]))
fig, ax = plt.subplots()
ax.plot(rng.standard_normal(20000))
print("ready", flush=True)
for i in range(10**6):
    data = rng.standard_normal(300_000 + 1000 * (i % 7))  # a few MB: the kill lands inside a write
    atomic.savez(f"{out}/a.npz", x=data, i=np.array(i))
    rows = "\n".join(f"{i},{k},{v:.17g}" for k, v in enumerate(data[:20000]))
    atomic.write_text(f"{out}/b.csv", "i,k,v\n" + rows + "\nend\n")
    atomic.write_text(f"{out}/c.json", json.dumps(dict(i=i, v=data[:5000].tolist())))
    atomic.savefig(fig, f"{out}/d.png", dpi=60 + i % 5)
"""


def _check_whole(folder: Path) -> int:
    """Opens every file under its final name; returns how many."""
    import matplotlib.image as mpimg

    n = 0
    for p in sorted(folder.iterdir()):
        if p.name.startswith("."):
            continue
        if p.suffix == ".npz":
            with np.load(p) as z:
                assert z["x"].shape[0] >= 300_000 and int(z["i"]) >= 0
        elif p.suffix == ".csv":
            lines = p.read_text().splitlines()
            assert lines[0] == "i,k,v" and lines[-1] == "end" and len(lines) == 20002
        elif p.suffix == ".json":
            assert len(json.loads(p.read_text())["v"]) == 5000
        elif p.suffix == ".png":
            assert mpimg.imread(p).ndim == 3
        n += 1
    return n


def _kill_writer_at_random(folder: Path, seed: int, delay: float):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(folder), str(seed), atomic.__file__],
                            stdout=subprocess.PIPE, env=env, cwd=str(ROOT))
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready and proc.stdout.readline().strip() == b"ready"
        time.sleep(delay)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
    return proc.pid


def test_killed_writers_leave_whole_files_and_the_next_run_removes_their_temporaries(tmp_path, capsys):
    rng = random.Random(17)
    temps_seen = 0
    for k in range(6):
        _kill_writer_at_random(tmp_path, k, rng.uniform(0.0, 1.2))
        assert _check_whole(tmp_path) <= 4
        temps_seen += len([p for p in tmp_path.iterdir() if atomic.TEMP_MARK in p.name])
    assert _check_whole(tmp_path) >= 1  # at least one write finished
    left = [p for p in tmp_path.iterdir() if atomic.TEMP_MARK in p.name]
    # the next run (`flexwarp run --out` here; two-link, sweeps, plots and checkpoints do the same) removes them
    scene = ROOT / "examples" / "scenes" / "two_link.toml"
    assert cli.main(["run", str(scene), "--check", "--out", str(tmp_path / "run.npz")]) == 0
    assert not [p for p in tmp_path.iterdir() if atomic.TEMP_MARK in p.name], left
    assert _check_whole(tmp_path) >= 1
    print(f"{temps_seen} temporaries seen after 6 kills")


def test_temporaries_of_live_writers_are_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".x.npz{atomic.TEMP_MARK}{int(dead.stdout)}"
    live = tmp_path / f".y.npz{atomic.TEMP_MARK}{os.getpid()}"
    odd = tmp_path / f".z.npz{atomic.TEMP_MARK}99999999"
    for p in (stale, live, odd):
        p.write_bytes(b"partial")
    assert atomic.remove_stale_temps(tmp_path) == 2
    assert live.exists() and not stale.exists() and not odd.exists()


def test_an_interrupted_write_leaves_the_old_file(tmp_path):
    p = tmp_path / "r.json"
    atomic.write_text(p, '{"v": 1}')
    try:
        with atomic.atomic_path(p) as tmp:
            tmp.write_text('{"v": 2')  # a writer that fails half way
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    assert json.loads(p.read_text()) == {"v": 1} and [q.name for q in tmp_path.iterdir()] == ["r.json"]
