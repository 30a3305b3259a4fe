"""
Busy processes beside a run: the CPU load of a lab PC that runs other things too.

`busy_processes(n)` starts n processes that each spin one core for as long as the block
runs, and ends them afterwards.  Each also ends by itself when its parent is gone or after
`max_seconds`, so a crashed experiment leaves no load behind.
"""

from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import subprocess
import sys
import time

__all__ = ['busy_processes', 'steal_fraction', 'steal_seconds']

# Spin; every 0.1 s check that the parent lives and the time limit is not reached.
_SPIN = """
import os, sys, time
parent, end = int(sys.argv[1]), time.monotonic() + float(sys.argv[2])
while time.monotonic() < end and os.getppid() == parent:
    stop = time.monotonic() + 0.1
    while time.monotonic() < stop:
        pass
"""


@contextmanager
def busy_processes(n: int, max_seconds: float = 3600.0):
    """
    Run the block with `n` processes beside it, each keeping one core busy.

    Raises
    ------
    ValueError
        `n` negative.

    """
    if n < 0:
        raise ValueError(f'load = {n} must be >= 0 busy processes')
    procs = [
        subprocess.Popen([sys.executable, '-c', _SPIN, str(os.getpid()), str(max_seconds)],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
        for _ in range(n)
    ]
    try:
        yield procs
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def steal_seconds() -> float:
    """Return the CPU seconds the hypervisor took from this machine so far (0 on bare metal)."""
    try:
        fields = Path('/proc/stat').read_text().splitlines()[0].split()
        return int(fields[8]) / os.sysconf('SC_CLK_TCK')  # cpu user nice system idle ... steal
    except (OSError, IndexError, ValueError):
        return 0.0


def steal_fraction(began: float, stolen: float) -> float:
    """
    Return the share of this machine's CPU the hypervisor took since (`began`, `stolen`).

    `began`: time.monotonic() then, `stolen`: steal_seconds() then; per core, 0 to 1.
    """
    return (steal_seconds() - stolen) / ((time.monotonic() - began) * (os.cpu_count() or 1))
