"""flexwarp.compile_ahead (background compile of kernel modules, issue 16 item 7): modules are built by its threads
and not twice, a launch waits for them, a failed background build is reported by the launch as usual, and the
two-link study gives the same results with and without it."""
from __future__ import annotations

import importlib
import sys
import uuid

import numpy as np
import pytest
import warp as wp

from flexwarp.compile_ahead import CompileAhead
from flexwarp.studies import two_link as tl

GOOD = '''import warp as wp

wp.set_module_options({{"enable_backward": False}})


@wp.kernel
def fill(out: wp.array(dtype=wp.float64)):
    i = wp.tid()
    out[i] = wp.float64({value}) * wp.float64(i)
'''
BAD = '''import warp as wp

wp.set_module_options({{"enable_backward": False}})


@wp.kernel
def fill(out: wp.array(dtype=wp.float64)):
    i = wp.tid()
    out[i] = wp.float32({value}) + wp.float64(i)  # float32 + float64: a codegen error when the module is built
'''


@pytest.fixture
def fresh_modules(tmp_path, monkeypatch):
    """make(source) -> a new Python module of one kernel whose Warp module is in no cache (unique constant)."""
    monkeypatch.syspath_prepend(str(tmp_path))
    made = []

    def make(source):
        name = f"ahead_{uuid.uuid4().hex[:12]}"
        (tmp_path / f"{name}.py").write_text(source.format(value=1.0 + len(made) + uuid.uuid4().int % 1000 / 7.0))
        made.append(name)
        return importlib.import_module(name)

    yield make
    for name in made:
        sys.modules.pop(name, None)


def test_modules_are_built_by_its_threads_and_a_launch_waits_for_them(fresh_modules):
    mods = [fresh_modules(GOOD) for _ in range(3)]
    names = [m.__name__ for m in mods]
    out = wp.zeros(4, dtype=wp.float64, device="cpu")
    with CompileAhead(names, "cpu", threads=2) as ahead:
        wp.launch(mods[2].fill, dim=4, outputs=[out], device="cpu")  # last in the queue: moved up and waited for
        assert all("load" in wp.get_module(n).__dict__ for n in names)  # the per-module locks are in place
    assert sorted(ahead.loaded_by) == sorted(names)
    assert all(who.startswith("flexwarp-compile-") for who in ahead.loaded_by.values()), ahead.loaded_by
    assert not ahead.errors
    assert all("load" not in wp.get_module(n).__dict__ for n in names)  # removed by close()
    ref = wp.zeros(4, dtype=wp.float64, device="cpu")
    wp.launch(mods[2].fill, dim=4, outputs=[ref], device="cpu")  # after close(): Warp's own load path
    assert out.numpy()[1] != 0.0 and np.array_equal(out.numpy(), ref.numpy())


def test_a_failed_background_build_is_raised_by_the_launch(fresh_modules):
    bad = fresh_modules(BAD)
    out = wp.zeros(2, dtype=wp.float64, device="cpu")
    with CompileAhead([bad.__name__], "cpu", threads=1) as ahead:
        ahead.wait()
        assert bad.__name__ in ahead.errors
        with pytest.raises(Exception):  # noqa: B017 - whatever Warp raises without CompileAhead
            wp.launch(bad.fill, dim=2, outputs=[out], device="cpu")


def test_no_threads_is_warp_as_usual(fresh_modules):
    mod = fresh_modules(GOOD)
    with CompileAhead([mod.__name__], "cpu", threads=0) as ahead:
        assert "load" not in wp.get_module(mod.__name__).__dict__
    assert not ahead.loaded_by


@pytest.mark.parametrize("label", ["RR", "FF2"])
def test_kernel_modules_cover_what_a_run_launches(label, monkeypatch, device):
    launched = set()
    launch = wp.launch

    def recording(kernel, *args, **kwargs):
        launched.add(kernel.module.name)
        return launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", recording)
    tl.run(label, dt=0.1, t_end=0.3, device=device)
    assert launched and launched <= set(tl.kernel_modules([label])), launched
    assert ("flexwarp.kernels.beam_element" in tl.kernel_modules([label])) == ("F" in label)


def test_study_uses_it_and_gives_the_same_results(tmp_path, monkeypatch, device):
    import flexwarp.compile_ahead as ca

    made = []

    class Recording(ca.CompileAhead):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(ca, "CompileAhead", Recording)
    kw = dict(steps=[0.1], models=("RR", "FR"), device=device, progress=False, echo=lambda s: None)
    rows_on, _ = tl.study(out_dir=tmp_path / "on", compile_threads=2, **kw)
    rows_off, _ = tl.study(out_dir=tmp_path / "off", compile_threads=0, **kw)
    on_cpu = wp.get_device(device).is_cpu
    assert [m.threads for m in made] == [2, 0]
    assert made[0].names == (tl.kernel_modules(["RR", "FR"]) if on_cpu else [])
    assert all(not t.is_alive() for t in made[0]._workers) and (len(made[0]._workers) == 2) == on_cpu
    for lab in ("RR", "FR"):
        a = tl.TwoLinkResult.load(tmp_path / "on" / tl.run_file_name(lab, 0.1))
        b = tl.TwoLinkResult.load(tmp_path / "off" / tl.run_file_name(lab, 0.1))
        for field in ("t", "tip", "q", "status", "fail_time", "newton_iters"):
            assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), (lab, field)
    assert [r["iters"] for r in rows_on] == [r["iters"] for r in rows_off]


def test_an_error_in_the_block_does_not_wait_and_leaves_warp_as_usual(fresh_modules):
    mods = [fresh_modules(GOOD) for _ in range(2)]
    with pytest.raises(ValueError):
        with CompileAhead([m.__name__ for m in mods], "cpu", threads=1):
            raise ValueError("stop")
    assert all("load" not in wp.get_module(m.__name__).__dict__ for m in mods)
    out = wp.zeros(3, dtype=wp.float64, device="cpu")
    wp.launch(mods[1].fill, dim=3, outputs=[out], device="cpu")  # built here if the thread had not got to it
    assert out.numpy()[2] != 0.0


@pytest.mark.parametrize("text,expect", [("3", 3), ("0", 0), (" 2 ", 2), ("two", None), ("-1", None), ("1.5", None)])
def test_compile_threads_variable_is_checked(monkeypatch, text, expect):
    from flexwarp.compile_ahead import THREADS_ENV, default_threads
    from flexwarp.errors import InputError

    monkeypatch.setenv(THREADS_ENV, text)
    if expect is None:
        with pytest.raises(InputError, match=f"^{THREADS_ENV}: expected an integer >= 0, got "):
            default_threads()
    else:
        assert default_threads() == expect
