"""Every output file is written whole: a temporary file in the same folder, fsync, then rename.

An interrupted writer leaves no file under the final name and at most a `.<name>.tmp-<pid>` file beside it, which
`remove_stale_temps` (called by the commands before they write) deletes.
"""
from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

TEMP_MARK = ".tmp-"


def _temp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}{TEMP_MARK}{os.getpid()}")


@contextlib.contextmanager
def atomic_path(path):
    """Yields a temporary path beside `path`; on normal exit it is fsynced and renamed onto `path`."""
    path = Path(path)
    tmp = _temp_path(path)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_folder(path.parent)
    finally:
        if tmp.exists():
            tmp.unlink()


def _fsync_folder(folder: Path):
    """Makes the rename durable (best effort: not every file system lets a folder be opened)."""
    try:
        fd = os.open(folder if str(folder) else ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _writer_alive(name: str) -> bool:
    """Whether the process whose pid ends a temporary file's name still runs (its file is then not stale)."""
    pid = name.rsplit(TEMP_MARK, 1)[-1]
    if not pid.isdigit():
        return False
    if int(pid) == os.getpid():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return int(pid) < 2**22  # a live process of another user (or a pid beyond any): keep it
    return True


def write_bytes(path, data: bytes):
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def write_text(path, text: str):
    write_bytes(path, text.encode("utf-8"))


def savez(path, **arrays):
    """np.savez to `path` (exactly that name: no ".npz" is appended), written whole."""
    import numpy as np

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_bytes(path, buf.getvalue())


def savefig(fig, path, **kwargs):
    """matplotlib Figure.savefig to `path`, written whole (format from the suffix)."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=kwargs.pop("format", path.suffix.lstrip(".") or "png"), **kwargs)
    write_bytes(path, buf.getvalue())


def remove_stale_temps(folder) -> int:
    """Removes temporary files left in `folder` by interrupted writers (those whose process no longer runs: a
    writer still at work in the same folder keeps its file); returns how many."""
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    n = 0
    for p in folder.iterdir():
        if p.name.startswith(".") and TEMP_MARK in p.name and p.is_file() and not _writer_alive(p.name):
            with contextlib.suppress(OSError):
                p.unlink()
                n += 1
    return n


def check_writable(path, what: str = "output") -> Path:
    """Checks before a run that `path` can be written (its folder exists or can be made, and is writable);
    raises InputError naming the option otherwise. Returns the path."""
    from flexwarp.errors import InputError

    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InputError(f"{what} {str(path)!r} is a directory, expected a file name")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{what} {str(path)!r}: cannot create folder {str(folder)!r} ({e.strerror})") from None
    if not os.access(folder, os.W_OK):
        raise InputError(f"{what} {str(path)!r}: folder {str(folder)!r} is not writable")
    return path
