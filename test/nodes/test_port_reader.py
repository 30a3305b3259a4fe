"""The motor node's port reader: bytes stamped when they arrived, not when they are taken."""

import os
import pty
import time

import pytest
from risley_motor_node.port_reader import PortReader
import serial


@pytest.fixture
def link():
    master, slave = pty.openpty()
    port = serial.Serial(os.ttyname(slave), 1000000, timeout=0)
    yield master, port
    port.close()
    os.close(master)
    os.close(slave)


def test_chunks_carry_their_arrival_times_however_late_they_are_taken(link):
    master, port = link
    reader = PortReader(port, time.monotonic)
    try:
        written = []
        for k in range(5):  # 5 replies 40 ms apart, none taken meanwhile
            written.append(time.monotonic())
            os.write(master, bytes([k]) * 8)
            time.sleep(0.04)
        time.sleep(0.06)
        taken_at = time.monotonic()
        chunks = reader.take()
    finally:
        reader.stop()
    assert b''.join(c[2] for c in chunks) == b''.join(bytes([k]) * 8 for k in range(5))
    arrivals = {c[2][0]: c[0] for c in chunks}  # the first byte of each chunk names its write
    assert sorted(arrivals) == list(range(5)), [c[2] for c in chunks]
    for k, t in enumerate(written):
        assert 0.0 <= arrivals[k] - t < 0.015, (k, arrivals[k] - t)  # not the take's time
    assert taken_at - arrivals[4] > 0.05
    assert all(c[0] == pytest.approx(c[1], abs=0.002) for c in chunks)  # the clock given


def test_wait_returns_when_bytes_arrive_and_stop_ends_the_thread_at_once(link):
    master, port = link
    reader = PortReader(port, time.monotonic)
    try:
        began = time.monotonic()
        assert not reader.wait(0.05)  # nothing on the line: the whole wait
        assert time.monotonic() - began >= 0.045
        os.write(master, b'abc')
        began = time.monotonic()
        assert reader.wait(1.0) and time.monotonic() - began < 0.2
        assert [c[2] for c in reader.take()] == [b'abc'] and reader.take() == []
    finally:
        began = time.monotonic()
        reader.stop()
    assert time.monotonic() - began < 0.2  # woken by its pipe, not a poll timeout
    assert not reader._thread.is_alive()


def test_a_read_error_is_raised_after_the_bytes_before_it():
    master, slave = pty.openpty()
    port = serial.Serial(os.ttyname(slave), 1000000, timeout=0)
    reader = PortReader(port, time.monotonic)
    try:
        os.write(master, b'last words')
        assert reader.wait(1.0)
        time.sleep(0.05)
        os.close(master)  # the far end is gone: reads fail (EIO on a pty)
        deadline = time.monotonic() + 2.0
        while reader._error is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert b''.join(c[2] for c in reader.take()) == b'last words'
        with pytest.raises((serial.SerialException, OSError)):
            reader.take()
    finally:
        reader.stop()
        port.close()
        os.close(slave)
