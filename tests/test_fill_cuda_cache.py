"""bench/fill_cuda_cache.py: a CPU run leaves, for every module it loads, the CUDA binary under the name Warp's own
naming gives a CUDA load of that module (so a GPU process with this cache loads it instead of compiling)."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent('''
    import sys
    import warp as wp

    @wp.kernel
    def scale(x: wp.array(dtype=wp.float64), s: wp.float64):
        i = wp.tid()
        x[i] = s * x[i]

    x = wp.ones(4, dtype=wp.float64, device="cpu")
    wp.launch(scale, dim=4, inputs=[x, wp.float64(2.0)], device="cpu")
    assert x.numpy().tolist() == [2.0] * 4
    module = scale.module
    ident = module.get_module_identifier(module.options["block_dim"])  # the CUDA launch's block size
    name = module._get_compile_output_name(None, output_arch=90, use_ptx=False)
    open(sys.argv[1], "w").write(ident + "/" + name)
''')


def test_cpu_run_leaves_the_cubin_a_cuda_load_looks_for(tmp_path):
    script = tmp_path / "tiny.py"
    script.write_text(SCRIPT)
    cache, names = tmp_path / "cache", tmp_path / "names.txt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "fill_cuda_cache.py"), "--cache", str(cache),
                        "--arch", "90", "--", str(script), str(names)], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rel = names.read_text()
    found = list(cache.glob(f"*/{rel}"))
    assert len(found) == 1 and found[0].stat().st_size > 1000, (rel, sorted(p.name for p in cache.rglob("*")))
    assert found[0].read_bytes()[:4] == b"\x7fELF"  # a cubin is an ELF image
    assert "1 module(s)" in r.stderr


def test_bad_arguments_are_one_line(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "fill_cuda_cache.py"), "--cache", str(tmp_path),
                        "--arch", "sm90", "--", str(tmp_path / "none.py")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "comma-separated integers" in r.stderr.strip().splitlines()[-1]
