"""Take a local Ray instance down with the process that started it, even when that is SIGKILLed.

Ray ties its GCS and raylet to the driver that started them, but the raylet's agents
(DashboardAgent, RuntimeEnvAgent) only notice the raylet is gone after their own timeouts and
outlive a killed driver by about a minute; a worker in the middle of a job may outlive it longer.
:func:`watch` starts a small watcher process in a session of its own (so the Ctrl-C that reaches
the driver's process group does not reach it) that holds the read end of a pipe whose write end
only the driver has. Every ``interval`` seconds it records the driver's descendants (from
``/proc``, with their start times, so a reused PID is never mistaken for one of them); when the
pipe closes — the driver exited, however it exited — it sends SIGTERM to every recorded process
still alive, then SIGKILL to those that have not gone within a second. Linux only (elsewhere
:func:`watch` does nothing).
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent PID, start time in clock ticks) of a live process, or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (name) ": state is field 3
    return int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """Every live descendant of ``root``: PID -> start time."""
    children: dict[int, list[int]] = {}
    started: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None:
            children.setdefault(st[0], []).append(int(entry))
            started[int(entry)] = st[1]
    found, todo = {}, list(children.get(root, []))
    while todo:
        pid = todo.pop()
        if pid in started and pid not in found:
            found[pid] = started[pid]
            todo += children.get(pid, [])
    return found


def _signal_all(known: dict[int, int], sig: int) -> list[int]:
    """Send ``sig`` to the recorded processes still alive (same PID, same start time)."""
    alive = [pid for pid, start in known.items() if (st := _stat(pid)) is not None and st[1] == start]
    for pid in alive:
        try:
            os.kill(pid, sig)
        except OSError:
            pass
    return alive


def watch() -> int | None:
    """Start the watcher for this process; returns the pipe's write end (close it to end the watch
    and take down whatever is left), or None where /proc is not available."""
    if not sys.platform.startswith("linux"):
        return None
    read, write = os.pipe()  # both ends not inheritable: Ray's own children never hold the write end
    subprocess.Popen([sys.executable, "-m", "covert_hunt.experiments.reaper", str(os.getpid())],
                     stdin=read, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                     start_new_session=True, close_fds=True)
    os.close(read)
    return write


def main(driver: int, interval: float = 1.0) -> None:
    me = os.getpid()
    known: dict[int, int] = {}
    while True:
        readable, _, _ = select.select([sys.stdin], [], [], interval)
        if readable and not os.read(sys.stdin.fileno(), 1):
            break  # end of file: the driver closed the pipe or died
        known.update({pid: start for pid, start in descendants(driver).items() if pid != me})
    if _signal_all(known, signal.SIGTERM):
        time.sleep(1.0)
        _signal_all(known, signal.SIGKILL)


if __name__ == "__main__":
    main(int(sys.argv[1]))
