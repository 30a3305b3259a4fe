"""The nodes' rate-limited log: decided before rclpy's logger is called, per key."""

from pathlib import Path
import re
import threading

import pytest
from risley_ros import diagnostics

ROOT = Path(__file__).resolve().parents[2]


class FakeLogger:

    def __init__(self):
        self.lines = []

    def warning(self, message, **kwargs):
        self.lines.append(('warning', message, kwargs))

    def error(self, message, **kwargs):
        self.lines.append(('error', message, kwargs))

    def info(self, message, **kwargs):
        self.lines.append(('info', message, kwargs))


@pytest.fixture
def clock(monkeypatch):
    now = [1000.0]
    monkeypatch.setattr(diagnostics.time, 'monotonic', lambda: now[0])
    return now


def test_one_line_per_period_and_key_and_none_reaches_rclpy_between(clock):
    logger = FakeLogger()
    log = diagnostics.ThrottledLog(logger, period=2.0)
    for i in range(1000):  # 500 calls a second for 2 s of each key
        clock[0] = 1000.0 + i * 0.002
        log.warning('a', f'a {i}')
        log.error('b', f'b {i}')
    assert logger.lines == [('warning', 'a 0', {}), ('error', 'b 0', {})]
    clock[0] = 1002.0  # the period is over
    log.warning('a', 'a again')
    log.warning('a', 'a once more')
    assert logger.lines[-1] == ('warning', 'a again', {})
    assert len(logger.lines) == 3


def test_a_period_per_call_and_info_once(clock):
    logger = FakeLogger()
    log = diagnostics.ThrottledLog(logger, period=2.0)
    log.warning('port', 'first', period=10.0)
    clock[0] += 5.0
    log.warning('port', 'within 10 s', period=10.0)
    clock[0] += 5.0
    log.warning('port', 'after 10 s', period=10.0)
    clock[0] += 5.0
    log.warning('port', 'after 5 s, the default period')
    for _ in range(3):
        log.info_once('start', 'waiting')
        clock[0] += 1e6
    assert [m for _, m, _ in logger.lines] == [
        'first', 'after 10 s', 'after 5 s, the default period', 'waiting']


def test_threads_calling_at_once_log_one_line():
    logger = FakeLogger()
    log = diagnostics.ThrottledLog(logger, period=60.0)
    start = threading.Barrier(8)

    def call():
        start.wait()
        for _ in range(200):
            log.warning('k', 'busy')

    threads = [threading.Thread(target=call) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(logger.lines) == 1


def _rclpy_filters(paths):
    return [
        f'{path.name}:{n}'
        for path in paths
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r'throttle_duration_sec\s*=|\bonce\s*=\s*True', line)
    ]


def test_no_node_uses_rclpys_own_throttle_or_once(tmp_path):
    # They inspect the caller's source file before filtering: too dear on a hot path.
    assert _rclpy_filters(ROOT.glob('risley_*/risley_*/**/*.py')) == []
    sample = tmp_path / 'node.py'
    sample.write_text("log.warning('x', throttle_duration_sec=2.0)\nlog.info('y', once=True)\n")
    assert _rclpy_filters([sample]) == ['node.py:1', 'node.py:2']
