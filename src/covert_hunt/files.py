"""Writing files so that no reader ever sees half of one (write beside, then rename), and one
writer at a time per folder (an advisory lock that names its holder)."""

from __future__ import annotations

import fcntl
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from covert_hunt.config import ConfigError


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".partial") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write to; when the block ends without an error
    it is renamed over ``path`` (atomic on POSIX), otherwise removed. ``suffix`` must keep any
    extension a writer insists on (``np.savez`` appends ``.npz`` to names without it)."""
    path = Path(path)
    # one temporary name per process: two writers of one path never delete each other's file
    tmp = path.with_name(f"{path.name}.{os.getpid()}{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: str | Path, text: str) -> Path:
    """``Path.write_text``, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


@contextmanager
def folder_lock(folder: str | Path, what: str, name: str = ".lock") -> Iterator[None]:
    """Hold ``folder/name`` while the block runs; a second process is refused at once, in one
    line naming the process that holds it (``what``: what the holder is doing there)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    handle = (folder / name).open("a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise ConfigError(f"{holder} is {what} '{folder}'; wait for it to finish or use another --out") from None
    try:
        handle.seek(0)
        handle.truncate()
        handle.write(f"process {os.getpid()}")
        handle.flush()
        yield
    finally:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


@contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C back while the block runs, then raise it: a C library writing a file (h5py)
    can swallow a KeyboardInterrupt raised inside it ("Exception ignored ..."), so the command
    would finish as if nothing happened. Outside the main thread, or where Ctrl-C is ignored, a
    no-op."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield  # (a process that ignores Ctrl-C, e.g. started in the background, keeps ignoring it)
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt
