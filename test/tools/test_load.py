"""`--load N`: busy processes beside a run, bounded and ended afterwards."""

import os
import signal
import subprocess
import sys
import time

import pytest
from risley_tools.load import busy_processes


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_the_busy_processes_run_during_the_block_and_end_after():
    """Start n spinning processes for the block and end every one of them afterwards."""
    with busy_processes(2) as procs:
        time.sleep(0.3)
        assert len(procs) == 2 and all(p.poll() is None for p in procs)
    assert all(p.poll() is not None for p in procs)


def test_the_busy_processes_end_when_their_parent_is_killed():
    """Leave no load behind: a parent killed with SIGKILL takes its busy processes along."""
    parent = subprocess.Popen(
        [sys.executable, '-c',
         'import time\nfrom risley_tools.load import busy_processes\n'
         'with busy_processes(2) as procs:\n'
         '    print(*[p.pid for p in procs], flush=True)\n'
         '    time.sleep(60)\n'],
        stdout=subprocess.PIPE, text=True,
    )
    pids = [int(x) for x in parent.stdout.readline().split()]
    assert len(pids) == 2 and all(_alive(pid) for pid in pids)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 3.0
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in pids)


def test_a_negative_load_is_refused():
    """Refuse a negative number of busy processes, naming it."""
    with pytest.raises(ValueError, match='load = -1'):
        with busy_processes(-1):
            pass
