"""Fuzz the input edge (issue 17 item 2): mutated scene files, URDF files and sweep configs, each validated in its
own process with a time limit and a memory limit, and the outcomes counted.

    python bench/fuzz_inputs.py --count 10000 --jobs 2 --write bench/RESULTS.md

Seeds: examples/scenes/*.toml, examples/urdf/*.urdf (through examples/scenes/urdf_two_link.toml) and sweep configs
(examples/sweep_ff.toml and two variants). Mutations: text (lines deleted, duplicated, swapped, truncated, garbage
and non-UTF-8 bytes, numbers replaced by huge, tiny, subnormal, non-finite and thousand-digit ones, strings by special
paths, deep nesting) and structure (keys deleted or added, values replaced by other types, tables repeated up to
thousands of times, big element counts), special paths (/dev/zero, /proc/self/mem, a fifo, a directory, a sparse
10 GB file) and command-line options of `flexwarp run` (huge --batch, subnormal --dt, unavailable --device).

Each case runs in a child process forked from a server that imported flexwarp once (a fresh interpreter per case
would spend seconds importing Warp): the child sets RLIMIT_AS (4 GB) and runs the validation path - `flexwarp run
SCENE --check` through flexwarp.cli.main (load_scene with its mechanism check, then the size checks of the run) or,
for a sweep config, SweepConfig.load and the sample checks that `flexwarp sweep` runs before anything. The parent
kills a child after --timeout seconds. The children run with a small budget (FLEXWARP_MAX_MEMORY_GB=2,
FLEXWARP_MAX_CONSTRAINTS=600), so a size refusal comes before any large allocation.

Outcomes: accepted (exit 0); clean rejection (exit 2, one error line naming the file or option and the field);
rejection without field (exit 2, one line naming the file or option only); internal error (any other exit, a
traceback, an error message of several lines); hang (killed after the timeout); memory (MemoryError or more than the
limit). Goal: 0 internal errors, 0 hangs, 0 memory.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import resource
import shutil
import signal
import sys
import time
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "examples" / "scenes").glob("*.toml"))
URDF_SCENE = ROOT / "examples" / "scenes" / "urdf_two_link.toml"
URDF = ROOT / "examples" / "urdf" / "two_link.urdf"
SWEEP = ROOT / "examples" / "sweep_ff.toml"
CHILD_ENV = {"FLEXWARP_MAX_MEMORY_GB": "2", "FLEXWARP_MAX_CONSTRAINTS": "600"}
OUTCOMES = ("accepted", "clean rejection", "rejection without field", "internal error", "hang", "memory")

NUMBERS = ["1e308", "-1e308", "1e400", "-0.0", "0", "-1", "5e-324", "1e-320", "1e-300", "1e300", "nan", "inf",
           "-inf", "9" * 20, "9" * 400, "9" * 5000, "0x" + "f" * 2000, "1_000_000", "2.5", "1e40", "1e-40", "10000",
           "100000", "4294967296", "18446744073709551616", "9223372036854775807", "true", '"7"', "[1, 2]", "{}"]
DEEP = [50, 1000, 100_000]


def special_paths(work: Path) -> list:
    """Paths a file name may be mutated into: devices, a fifo, a directory, a sparse 10 GB file, missing files."""
    fifo, sparse, folder = work / "fifo", work / "sparse.bin", work / "folder"
    if not fifo.exists():
        os.mkfifo(fifo)
    folder.mkdir(exist_ok=True)
    if not sparse.exists():
        with open(sparse, "wb") as f:
            f.truncate(10 * 2**30)
    link = work / "zero_link"
    if not link.exists():
        link.symlink_to("/dev/zero")
    return ["/dev/zero", "/proc/self/mem", "/dev/urandom", "/proc/self/maps", str(fifo), str(folder), str(sparse),
            str(link), str(work / "missing.urdf"), "", "x" * 5000, "/", "\x00bad"]


# ---- a tiny TOML writer (inline tables only: enough for mutated data) ----
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if abs(v) < 10**4000 else "0"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v)))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return json.dumps(str(v))


def dump_toml(data: dict) -> str:
    return "".join(f"{json.dumps(str(k))} = {_value(v)}\n" for k, v in data.items())


# ---- mutations ----
def _paths(data, prefix=()):
    out = [prefix] if prefix else []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _paths(v, prefix + (i,))
    return out


def _special_value(rng, paths):
    pool = [None, "", "x" * 100_000, -1, 0, 1e308, -1e308, 5e-324, 1e-300, 2**63, 2**64, 10**25, math.nan, math.inf,
            True, [], {}, [1, 2], [0.0] * 100_000, {"a": {"b": 1}}, 10000, 1e30, 1e-30, 2.5, "ground", "link1.node9999",
            rng.choice(paths)]
    v = rng.choice(pool)
    if rng.random() < 0.05:
        d = rng.choice([40, 300])
        for _ in range(d):
            v = [v]
    return v


def mutate_structure(rng, data: dict, paths_pool) -> dict:
    """Deletes, replaces, repeats or adds values of parsed TOML."""
    for _ in range(rng.randint(1, 3)):
        paths = _paths(data)
        if not paths:
            break
        path = rng.choice(paths)
        parent = data
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        op = rng.random()
        if op < 0.2:
            del parent[key]
        elif op < 0.3 and isinstance(parent[key], list) and parent[key]:
            parent[key] = parent[key] * rng.choice([10, 100, 1000, 3000])  # big counts
        elif op < 0.4 and isinstance(parent, dict):
            parent[rng.choice(["elements", "every", "batch", "zzz", "urdf", "mass", "type"])] = \
                rng.choice([10000, 9999, 2**40, -5, "/dev/zero", 1e308, {"x": 1}])
        elif op < 0.5 and isinstance(parent, dict):
            parent[key] = rng.choice(paths_pool)
        else:
            parent[key] = _special_value(rng, paths_pool)
    return data


_NUMBER = re.compile(r"(?<![\w.\"'])-?\d+(\.\d+)?([eE][+-]?\d+)?(?![\w\"'])")
_STRING = re.compile(r'"[^"\n]*"')


def mutate_text(rng, text: str, paths_pool) -> bytes:
    """Line, byte, number, string and nesting mutations of a file's text."""
    lines = text.split("\n")
    for _ in range(rng.randint(1, 3)):
        op, i = rng.random(), rng.randrange(len(lines)) if lines else 0
        if not lines:
            lines = [""]
        if op < 0.1:
            del lines[i]
        elif op < 0.2:
            lines.insert(i, lines[i] * rng.choice([1, 2]))
        elif op < 0.25 and i + 1 < len(lines):
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
        elif op < 0.55:
            ms = list(_NUMBER.finditer(lines[i])) or list(_NUMBER.finditer("\n".join(lines)))
            if ms and _NUMBER.search(lines[i]):
                m = rng.choice(ms)
                lines[i] = lines[i][: m.start()] + rng.choice(NUMBERS) + lines[i][m.end():]
        elif op < 0.7:
            m = _STRING.search(lines[i])
            if m:
                lines[i] = lines[i][: m.start()] + json.dumps(rng.choice(paths_pool)) + lines[i][m.end():]
        elif op < 0.78:
            d = rng.choice(DEEP)
            o, c = ("[", "]") if rng.random() < 0.6 else ("{a=", "}")
            lines.insert(i, f"deep = {o * d}{'1' if o != '[' else ''}{c * d}")
        elif op < 0.85:
            lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)] + rng.choice(["[", "{", "\"", "'''", "=", "\\",
                                                                                   "\t", "\r", "# x", "]]"])
        elif op < 0.9:
            lines = lines[: i + 1]
            lines[-1] = lines[-1][: rng.randrange(len(lines[-1]) + 1)]
        elif op < 0.95:
            block = "\n".join(lines)
            return (block[: rng.randrange(len(block) + 1)]).encode() + bytes(rng.randrange(256) for _ in range(8))
        else:
            lines.insert(i, "a" * rng.choice([100, 10**6]) + " = 1")
    return "\n".join(lines).encode("utf-8", "surrogatepass")


# ---- cases ----
XML_MUTATIONS = ("<a>" * 100_000 + "</a>" * 100_000,
                 '<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
                 '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">]>',
                 '<link name="' + "L" * 10**6 + '"/>', "<joint>", "\x00", "<?xml version='1.0'?>")
CLI_OPTIONS = (["--batch", "100000000"], ["--batch", "9" * 5000], ["--dt", "5e-324"], ["--dt", "nan"],
               ["--t-end", "1e7"], ["--t-end", "1e300"], ["--device", "cuda:7"], ["--device", "nonsense"],
               ["--batch", "0"], ["--dt", "1e-300", "--t-end", "1e-300"], ["--batch", "4096"])


def _scene_text(seed: Path) -> str:
    text = seed.read_text()
    return text.replace('"../urdf/two_link.urdf"', json.dumps(str(URDF)))


def make_case(rng, n: int, work: Path, specials: list) -> dict:
    """Writes case n's files under work/case<n>/; returns {kind, path, args, dir}."""
    d = work / f"case{n}"
    d.mkdir(parents=True, exist_ok=True)
    r = rng.random()
    kind, args = "scene", []
    if r < 0.65 or r >= 0.95:
        seed = rng.choice(SCENES)
        text = _scene_text(seed)
        if r < 0.4:
            data = mutate_text(rng, text, specials)
        elif r < 0.65:
            data = dump_toml(mutate_structure(rng, tomllib.loads(text), specials)).encode()
        else:
            data = text.encode() if rng.random() < 0.5 else mutate_text(rng, text, specials)
            args = list(rng.choice(CLI_OPTIONS))
        (d / "scene.toml").write_bytes(data)
        path = d / "scene.toml"
    elif r < 0.8:
        urdf = URDF.read_text()
        if rng.random() < 0.3:
            i = urdf.index("<robot")
            j = urdf.index(">", i) + 1
            urdf = urdf[:j] + rng.choice(XML_MUTATIONS) + urdf[j:]
        else:
            urdf = mutate_text(rng, urdf, specials).decode("utf-8", "replace")
        (d / "model.urdf").write_text(urdf)
        target = str(d / "model.urdf") if rng.random() < 0.85 else rng.choice(specials)
        scene = URDF_SCENE.read_text().replace('"../urdf/two_link.urdf"', json.dumps(target))
        (d / "scene.toml").write_text(scene)
        path = d / "scene.toml"
    else:
        kind = "sweep"
        base = SWEEP.read_text()
        if rng.random() < 0.3:
            base = base.replace('sampler = "lhs"', 'sampler = "grid"').replace("samples = 64\n", "")
            base = re.sub(r"\[params\].*", '[params]\nd_outer = { dist = "uniform", low = 0.02, high = 0.04, num = 3 }'
                                            '\nE = { dist = "choice", values = [6e10, 7e10] }\n', base, flags=re.S)
        if rng.random() < 0.5:
            data = mutate_text(rng, base, specials)
        else:
            data = dump_toml(mutate_structure(rng, tomllib.loads(base), specials)).encode()
        (d / "sweep.toml").write_bytes(data)
        path = d / "sweep.toml"
    return dict(kind=kind, path=str(path), args=args, dir=str(d))


# ---- the child: one validation, exit code as the CLI's ----
def _check_sweep(path: str) -> int:
    from flexwarp.errors import InputError
    from flexwarp.studies.sweep.config import SweepConfig
    from flexwarp.studies.sweep.sampling import sample_values
    from flexwarp.studies.sweep.specs import check_samples

    try:
        cfg = SweepConfig.load(path)
        check_samples(cfg, sample_values(cfg))
        return 0
    except InputError as e:
        print(f"flexwarp sweep: error: {e}", file=sys.stderr)
        return 2
    except MemoryError:
        print("flexwarp sweep: internal error (MemoryError)", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - what the CLI reports as an internal error
        print(f"flexwarp sweep: internal error ({type(e).__name__}): {e}", file=sys.stderr)
        return 1


def _child(case: dict, out_path: str, mem_bytes: int):
    import traceback
    import warnings

    fd = os.open(out_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    rc = 91
    try:
        resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, mem_bytes))
        os.environ.update(CHILD_ENV)
        warnings.simplefilter("ignore")  # the error line is what is classified
        if case["kind"] == "sweep":
            rc = _check_sweep(case["path"])
        else:
            from flexwarp.cli import main

            rc = main(["run", case["path"], "--check", "--quiet", *case["args"]])
    except MemoryError:
        print("internal error (MemoryError)", file=sys.stderr)
        rc = 1
    except BaseException:  # noqa: BLE001 - a traceback is an internal error
        traceback.print_exc()
        rc = 91
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)


# ---- classification ----
_FIELD = re.compile(r"^(:\d+)?: [^:]{1,200}?: ")
_OPTIONS = ("--batch", "--dt", "--t-end", "--device", "FLEXWARP_")


def classify(case: dict, rc: int | None, output: str, maxrss_kb: int, mem_bytes: int) -> tuple[str, str]:
    """(outcome, the message) of a finished (rc) or killed (rc None) case."""
    lines = [ln for ln in output.splitlines() if ln.strip() and not ln.startswith("Warp ")]
    msg = lines[-1] if lines else ""
    if rc is None:
        return "hang", ""
    if "MemoryError" in output or maxrss_kb * 1024 > mem_bytes:
        return "memory", msg
    if rc == 0:
        return "accepted", ""
    if rc != 2 or len(lines) != 1 or ": error: " not in msg:
        return "internal error", " | ".join(lines[-3:])[:300]
    body = msg.split(": error: ", 1)[1]
    named_key = re.search(r"(missing required key|unknown key) '", body[:400]) is not None
    if any(body.startswith(o) or f" {o}" in body[:40] for o in _OPTIONS):
        return "clean rejection", msg
    for label in (case["path"], str(Path(case["dir"]) / "model.urdf"), str(URDF)):
        k = body.find(label)
        if k >= 0:
            rest = body[k + len(label):]
            if _FIELD.match(rest) or (k > 0 and ": " in body[:k]) or named_key:
                return "clean rejection", msg
            return "rejection without field", msg
    return "rejection without field", msg


# ---- the server ----
def _warm_up():
    """Imports flexwarp and loads every seed once in the server, so that children fork with Warp initialized and
    its CPU kernels loaded (a child then spends its time on validation only)."""
    from flexwarp.runtime import init_warp

    init_warp()
    from flexwarp.cli import build_parser
    from flexwarp.io.scene_loader import load_scene
    from flexwarp.studies.sweep.config import SweepConfig
    from flexwarp.studies.sweep.sampling import sample_values
    from flexwarp.studies.sweep.specs import check_samples

    build_parser()  # imports every command module: children import nothing
    for seed in SCENES:
        load_scene(seed)
    cfg = SweepConfig.load(SWEEP)
    check_samples(cfg, sample_values(cfg))


def run_cases(count: int, jobs: int, timeout: float, mem_gb: float, seed: int, work: Path, keep: Path, log):
    """Runs `count` cases, at most `jobs` at a time; returns (counts by outcome and kind, examples, seconds)."""
    rng = random.Random(seed)
    specials = special_paths(work)
    mem_bytes = int(mem_gb * 2**30)
    counts = {k: {o: 0 for o in OUTCOMES} for k in ("scene", "sweep", "all")}
    examples: dict = {o: [] for o in OUTCOMES}
    running: dict = {}
    n, t0 = 0, time.time()
    while n < count or running:
        while n < count and len(running) < jobs:
            case = make_case(rng, n, work, specials)
            out = str(Path(case["dir"]) / "out.txt")
            pid = os.fork()
            if pid == 0:
                _child(case, out, mem_bytes)
            running[pid] = (case, out, time.time())
            n += 1
        time.sleep(0.005)
        for pid, (case, out, started) in list(running.items()):
            done, status, usage = os.wait4(pid, os.WNOHANG)
            rc = None
            if done == 0:
                if time.time() - started < timeout:
                    continue
                os.kill(pid, signal.SIGKILL)
                _, status, usage = os.wait4(pid, 0)
            else:
                rc = os.waitstatus_to_exitcode(status)
            del running[pid]
            text = Path(out).read_text(errors="replace") if Path(out).exists() else ""
            outcome, msg = classify(case, rc, text, usage.ru_maxrss, mem_bytes)
            counts[case["kind"]][outcome] += 1
            counts["all"][outcome] += 1
            if outcome not in ("accepted", "clean rejection") and len(examples[outcome]) < 20:
                examples[outcome].append(f"{case['dir']} {' '.join(a[:40] for a in case['args'])}: {msg[:300]}")
                shutil.copytree(case["dir"], keep / Path(case["dir"]).name, dirs_exist_ok=True)
            shutil.rmtree(case["dir"], ignore_errors=True)
            done_n = sum(counts["all"].values())
            if log and done_n % 500 == 0:
                print(f"{done_n}/{count} cases, {time.time() - t0:.0f} s: {counts['all']}", file=sys.stderr)
    return counts, examples, time.time() - t0


def table(counts, args, seconds) -> str:
    from flexwarp.provenance import git_commit

    head = (f"Input fuzzing (bench/fuzz_inputs.py, issue 17): commit {git_commit()}, {os.cpu_count()} CPU cores, "
            f"{args.count} cases, seed {args.seed}, {args.jobs} at a time, timeout {args.timeout:g} s, RLIMIT_AS "
            f"{args.memory_gb:g} GB, child budget {', '.join(f'{k}={v}' for k, v in CHILD_ENV.items())}; "
            f"{seconds:.0f} s in all.\n\n")
    lines = ["| inputs | " + " | ".join(OUTCOMES) + " |", "|---|" + "---|" * len(OUTCOMES)]
    for kind, label in (("scene", "scene + URDF files, run options"), ("sweep", "sweep configs"), ("all", "all")):
        lines.append(f"| {label} | " + " | ".join(str(counts[kind][o]) for o in OUTCOMES) + " |")
    return head + "\n".join(lines) + "\n"


def write_results(path: Path, text: str):
    """Replaces this script's section of bench/RESULTS.md (or appends it), written whole."""
    from flexwarp.io.atomic import write_text

    title = "## Input fuzzing (issue 17)"
    old = path.read_text() if path.exists() else ""
    section = f"{title}\n\n{text}"
    if title in old:
        start = old.index(title)
        nxt = old.find("\n## ", start + len(title))
        new = old[:start] + section + (old[nxt + 1:] if nxt >= 0 else "")
    else:
        new = old.rstrip("\n") + "\n\n" + section
    write_text(path, new)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--count", type=int, default=10_000, help="cases to run")
    p.add_argument("--jobs", type=int, default=2, help="cases run at a time")
    p.add_argument("--timeout", type=float, default=20.0, help="seconds before a case counts as a hang")
    p.add_argument("--memory-gb", type=float, default=4.0, help="RLIMIT_AS of each case [GiB]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--work", default="/tmp/flexwarp_fuzz", help="folder of the case files")
    p.add_argument("--keep", default="/tmp/flexwarp_fuzz_kept", help="cases that were not accepted or cleanly "
                                                                     "rejected are copied here")
    p.add_argument("--write", default=None, help="also write the table into this RESULTS.md (its own section)")
    p.add_argument("--examples", action="store_true", help="print the messages of every outcome but clean ones")
    args = p.parse_args(argv)
    sys.setrecursionlimit(20_000)  # the writer of mutated data recurses on deep values
    work, keep = Path(args.work), Path(args.keep)
    shutil.rmtree(keep, ignore_errors=True)
    work.mkdir(parents=True, exist_ok=True)
    keep.mkdir(parents=True, exist_ok=True)
    _warm_up()
    counts, examples, seconds = run_cases(args.count, args.jobs, args.timeout, args.memory_gb, args.seed, work, keep,
                                          log=True)
    text = table(counts, args, seconds)
    print(text)
    for outcome, msgs in examples.items():
        if msgs and (args.examples or outcome in ("internal error", "hang", "memory")):
            print(f"{outcome}:")
            for m in msgs:
                print(f"  {m}")
    if args.write:
        write_results(Path(args.write), text)
    bad = sum(counts["all"][o] for o in ("internal error", "hang", "memory"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
