"""Processes a test did not start itself but must stop: the children of a process it started.

`airball fly` starts `airball-sitl` and `airball-autopilot` as its own children, with
`--parent-pid`: when the runner dies, even by SIGKILL, the kernel sends each a SIGINT
(PR_SET_PDEATHSIG) and they shut down. A test that kills the runner still stops any survivor
itself, by PID, so that a child caught mid-startup or wedged never outlives the test. Their PIDs are read from /proc *before* the runner is killed (afterwards
they are re-parented and can no longer be told from anyone else's processes), together with each
one's start time, so that a PID reused by the kernel in between is never signalled.
"""
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class ProcId:
    """A PID pinned to one process: (pid, start time in clock ticks since boot, name)."""

    pid: int
    start_ticks: int
    # Not part of the identity: a child seen between fork and exec still has its parent's name.
    comm: str = field(compare=False)


def _stat_fields(pid: int):
    """/proc/PID/stat as (comm, fields after comm), or None if the process is gone."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # comm is in parentheses and may contain spaces or ')': split at the last ')'.
    lpar, rpar = raw.index("("), raw.rindex(")")
    return raw[lpar + 1:rpar], raw[rpar + 2:].split()


def proc_id(pid: int):
    """The ProcId of a running process (None if it is gone)."""
    st = _stat_fields(pid)
    if st is None:
        return None
    comm, rest = st
    # Field 22 of stat is starttime; `rest` starts at field 3 (state).
    return ProcId(pid, int(rest[22 - 3]), comm)


def children(pid: int):
    """The direct children of `pid` (every thread's children list), as ProcIds."""
    out = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            text = Path(f"/proc/{pid}/task/{tid}/children").read_text()
        except OSError:
            continue
        for c in text.split():
            p = proc_id(int(c))
            if p is not None:
                out.append(p)
    return out


def alive(p: ProcId) -> bool:
    """Still the same process (PID present with the same start time, not a zombie)."""
    now = _stat_fields(p.pid)
    if now is None:
        return False
    comm, rest = now
    return int(rest[22 - 3]) == p.start_ticks and rest[0] != "Z"


def kill(p: ProcId, sig=signal.SIGKILL, timeout=5.0) -> bool:
    """Signal `p` if it is still the same process; wait until it is gone. True if gone."""
    if alive(p):
        try:
            os.kill(p.pid, sig)
        except ProcessLookupError:
            return True
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not alive(p):
            return True
        time.sleep(0.01)
    return not alive(p)
