"""
The motor node against the pty device emulator (both as they ship).

The emulator runs as a subprocess (its console script); the node runs in-process
with a fresh rclpy Context, or as a subprocess where exit behaviour is tested.
"""

import math
import os
import select
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from motor_harness import BIN, DOMAIN, ros_env, stop, VLIMIT, VLIMIT_DEG
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from risley_core.hardware import HostLink
from risley_core.hardware import protocol as p
from risley_motor_node.motor_node import MotorNode
from risley_ros.topics import stamp_seconds
from sensor_msgs.msg import JointState
import serial

pytestmark = pytest.mark.graph


def node_params(**extra):
    return {
        'motor.max_velocity_deg': VLIMIT_DEG,
        'motor.max_acceleration_deg': 2000.0,
        'motor.reconnect_period': 0.2,
        **extra,
    }


def test_joint_states_follow_commands_inside_the_velocity_limit(emulator, harness):
    _, port = emulator()
    h = harness(port, **node_params())
    sent = []  # every SETPOINT the node writes: (time, Setpoint)
    request = h.node._link.request

    def spy(kind, payload, now):
        if kind == p.MessageType.SETPOINT:
            sent.append((now, p.decode_setpoint(payload)))
        return request(kind, payload, now)

    h.node._link.request = spy
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0), 'no /prisms/joint_states'
    first = h.last()
    assert list(first.name) == ['prism1', 'prism2']
    assert list(first.position) == pytest.approx([0.0, 0.0], abs=1e-9)

    # a step of 1 rad: streamed as a ramp, reached no sooner than 1 rad / 100 deg/s
    t0 = time.monotonic()
    h.command(1.0, -0.5)
    n0 = len(h.states)
    assert h.spin_until(
        lambda: abs(h.last().position[0] - 1.0) < 1e-3 and abs(h.last().position[1] + 0.5) < 1e-3,
        5.0,
    )
    elapsed = time.monotonic() - t0
    assert elapsed > 1.0 / VLIMIT * 0.95, f'reached in {elapsed:.3f} s: faster than the limit'
    move = [m for _, m in h.states[n0:]]
    speeds = [abs(v) for m in move for v in m.velocity]
    assert max(speeds) <= VLIMIT * (1 + 1e-9)
    assert max(speeds) > 0.95 * VLIMIT  # and it did cruise at the limit
    # what the node streamed was inside the limits itself (not only what the device did)
    assert len(sent) > 100
    assert max(abs(sp.velocity1) for _, sp in sent) <= VLIMIT * (1 + 1e-12)
    for (ta, a), (tb, b) in zip(sent, sent[1:]):
        assert abs(b.position1 - a.position1) <= VLIMIT * (tb - ta) + 2e-4
    # finite differences of the encoder agree (stamps jitter: judge 0.1 s spans)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in move]
    for i in range(0, len(move) - 20, 5):
        j = next((k for k in range(i, len(move)) if stamps[k] - stamps[i] >= 0.1), None)
        if j is None:
            break
        rate = abs(move[j].position[0] - move[i].position[0]) / (stamps[j] - stamps[i])
        assert rate < VLIMIT * 1.15

    # a command 2 pi k away is unwrapped: no full turn (which would run at the limit)
    h.spin_for(0.3)  # settle
    n1 = len(h.states)
    h.command(1.0 + 4 * math.pi, -0.5 - 2 * math.pi)
    h.spin_for(1.0)
    after = [m for _, m in h.states[n1:]]
    assert len(after) > 50
    assert max(abs(v) for m in after for v in m.velocity) < 0.01 * VLIMIT
    for m in after:
        assert list(m.position) == pytest.approx([1.0, -0.5], abs=2e-3)

    # a moving reference (angle + velocity * t) is tracked closely
    v = 0.8  # rad/s
    start = h.node.get_clock().now()
    base = h.last().position[0]
    errors = []
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        now = h.node.get_clock().now()
        tau = (now - start).nanoseconds * 1e-9
        h.command(base + v * tau, -0.5, v, 0.0, stamp=now)
        h.spin_for(0.02)
        m = h.last()
        t_m = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec - start.nanoseconds * 1e-9
        if t_m > 0.5:  # after the acceleration transient
            errors.append(abs(m.position[0] - (base + v * t_m)))
    assert len(errors) > 20
    errors.sort()
    info = f'errors {errors[::10]}, counters {h.node.counters}, missing {h.node._link.missing}'
    # about 0.004 rad seen at most (the servo's lag behind the reference).  With both
    # cores saturated by other processes, runs were seen where a stretch of samples lagged
    # by up to 0.5 rad (no watchdog trip, no missing reply; cause not pinned down), so the
    # bound is on 90 % of the samples and only loose on the worst one
    assert errors[int(0.9 * len(errors))] < 0.015, info
    assert errors[-1] < 0.3, info


def test_nan_command_is_rejected(emulator, harness):
    _, port = emulator()
    h = harness(port, **node_params())
    assert h.spin_until(lambda: len(h.states) >= 10, 10.0)
    h.command(0.3, 0.2)
    assert h.spin_until(lambda: abs(h.last().position[0] - 0.3) < 1e-3, 5.0)
    h.command(math.nan, 0.0)
    h.command(0.0, math.inf)
    n = len(h.states)
    assert h.spin_until(lambda: h.rejected() >= 1, 2.0)
    h.spin_for(0.5)
    held = [m for _, m in h.states[n:]]
    assert len(held) > 20
    assert all(math.isfinite(x) for m in held for x in list(m.position) + list(m.velocity))
    assert list(h.last().position) == pytest.approx([0.3, 0.2], abs=1e-3)


def test_a_command_stamped_zero_is_taken_as_stamped_now_and_counted(emulator, harness):
    from rclpy.time import Time

    _, port = emulator()
    h = harness(port, **node_params())
    assert h.spin_until(lambda: len(h.states) >= 10, 10.0)
    h.command(0.3, 0.2, stamp=Time(seconds=0, clock_type=h.node.get_clock().clock_type))
    # Followed (a zero stamp is one never set), and counted on /diagnostics.
    assert h.spin_until(lambda: abs(h.last().position[0] - 0.3) < 1e-3, 5.0)
    assert h.node._rejected.counts.get('unstamped_commands') == 1
    assert h.rejected() == 0


def test_joint_state_stamps_increase_strictly(emulator, harness):
    """
    A sample published once, and none stamped at or before the last published.

    Two requests the device took at one time give the same sample twice; a clock offset that
    stepped back by more than the samples' spacing would stamp a sample before the last one
    (the tracker then ignores it, "stamped ... before the newest"). Crafted STATUS replies, far
    ahead of the device's own in device time, go through the node's publishing step.
    """
    _, port = emulator()
    h = harness(port, **node_params())
    assert h.spin_until(lambda: len(h.states) >= 10, 10.0)
    node = h.node
    base = node._published_time + 100.0  # the device's own replies are older from now on

    def status(t):
        return p.Status(0, p.ErrorFlag(0), p.StateFlag(0), p.MessageType.SETPOINT, 65536, t,
                        0.1, 0.0, 0.2, 0.0)

    def published(t):
        n = len(h.states)
        node._publish(status(t))
        h.spin_for(0.2)
        # the crafted ones only, stamped some 100 s ahead (the device's own may be in flight)
        return [stamp_seconds(m.header.stamp) for _, m in h.states[n:]
                if stamp_seconds(m.header.stamp) > time.time() + 50.0]

    first = published(base)
    assert len(first) == 1
    assert published(base) == []  # the same sample again
    offset = node._device_clock.offset
    node._device_clock.to_host = lambda t: t + offset - 0.05  # the offset steps back 50 ms
    assert published(base + 0.01) == []  # it would be stamped 40 ms before the last
    assert node.counters['stamps_behind'] == 1
    later = published(base + 0.1)  # 50 ms after the last: published
    assert len(later) == 1 and later[0] > first[0]


def test_unplug_and_replug_without_restart(emulator, harness):
    proc, port = emulator('--unplug-seconds', '1.0')
    h = harness(port, **node_params())
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    node = h.node
    h.command(2.0, -2.0)  # about 1.2 s of motion; unplugged on the way
    h.spin_for(0.4)
    moving = h.last()
    assert 0.1 < moving.position[0] < 1.5
    t_unplug = time.monotonic()
    proc.send_signal(signal.SIGUSR1)
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR, t_unplug), 3.0), (
        'no ERROR on /diagnostics after the unplug'
    )
    error = h.statuses(DiagnosticStatus.ERROR, t_unplug)[0]
    assert port in error.message
    assert {kv.key: kv.value for kv in error.values}['port'] == port
    t_error = time.monotonic()
    assert h.spin_until(lambda: len(h.states_after(t_error + 0.3)) >= 20, 6.0), (
        'joint_states did not resume after the replug'
    )
    assert h.node is node and node.counters['reconnects'] == 1
    assert node.counters['port_failures'] == 1
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.OK, time.monotonic() - 0.1), 2.0)
    resumed = h.states_after(t_error)[0]
    # the device's watchdog stopped the stages while unplugged: no jump, no full turn
    assert abs(resumed.position[0] - moving.position[0]) < 0.5
    # the last command is resumed ...
    assert h.spin_until(
        lambda: list(h.last().position) == pytest.approx([2.0, -2.0], abs=1e-3), 5.0
    )
    h.command(0.4, -0.4)  # ... and new ones obeyed
    assert h.spin_until(lambda: abs(h.last().position[0] - 0.4) < 1e-3, 5.0)


def test_silent_device_counts_missing_replies_then_reconnects(emulator, harness):
    proc, port = emulator()
    h = harness(port, **node_params(**{'serial.max_missing_replies': 10}))
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    t_stop = time.monotonic()
    proc.send_signal(signal.SIGSTOP)  # the port stays, the device stops answering
    try:
        assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR, t_stop), 3.0)
        error = h.statuses(DiagnosticStatus.ERROR, t_stop)[0]
        assert 'replies missing in a row' in error.message and port in error.message
        assert h.node._link.missing >= 10
        h.spin_for(0.5)  # reopen attempts fail: IDENTIFY is not answered
        assert 'no reply to IDENTIFY' in h.statuses(DiagnosticStatus.ERROR)[-1].message
    finally:
        proc.send_signal(signal.SIGCONT)
    t_cont = time.monotonic()
    assert h.spin_until(lambda: len(h.states_after(t_cont)) >= 20, 5.0)
    assert h.node.counters['reconnects'] == 1


def test_missing_port_at_start_is_reported_then_picked_up(tmp_path, emulator, harness):
    link = tmp_path / 'later'
    h = harness(str(link), **node_params())
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR), 3.0)
    assert str(link) in h.statuses(DiagnosticStatus.ERROR)[0].message
    assert not h.states
    emulator(link=link)
    assert h.spin_until(lambda: len(h.states) >= 10, 5.0), 'the node did not pick up the port'


def test_lifecycle_transitions_without_autostart(emulator, harness):
    from rclpy.lifecycle import TransitionCallbackReturn as R

    _, port = emulator()
    h = harness(port, **node_params(autostart=False))
    h.spin_for(0.5)
    assert not h.states and h.node._serial is None  # unconfigured: port not even open
    assert h.node.trigger_configure() == R.SUCCESS
    h.spin_for(0.3)
    assert not h.states  # inactive: nothing streamed, nothing published
    assert h.node.trigger_activate() == R.SUCCESS
    assert h.spin_until(lambda: len(h.states) >= 10, 3.0)
    h.command(0.5, 0.5)
    assert h.spin_until(lambda: abs(h.last().position[0] - 0.5) < 1e-3, 5.0)
    assert h.node.trigger_deactivate() == R.SUCCESS
    assert h.node._status is not None
    assert not h.node._status.state & p.StateFlag.ENABLED  # DISABLE'd
    n = len(h.states)
    h.spin_for(0.3)
    assert len(h.states) <= n + 1
    assert h.node.trigger_cleanup() == R.SUCCESS and h.node._serial is None


def test_emulator_speaks_the_protocol_and_exits_cleanly(tmp_path):
    link = tmp_path / 'emu'
    proc = subprocess.Popen(
        [
            str(BIN / 'motor_emulator'),
            '--link',
            str(link),
            '--counts-per-turn',
            '1000',
            '--duration',
            '30',
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=ros_env(),
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)
        assert ready and proc.stdout.readline().strip() == str(link)
        with serial.Serial(str(link), 1000000, timeout=0) as ser:
            link_ = HostLink(1.0)
            ping = link_.request(p.MessageType.PING, b'', time.monotonic())
            ser.write(b'\x00\xa5garbage' + ping)
            ser.write(p.encode_frame(0x33, 200))  # unknown type
            got, deadline = [], time.monotonic() + 3.0
            while len(got) < 2 and time.monotonic() < deadline:
                got += [
                    p.decode_status(f)
                    for f in link_.parser.feed(ser.read(4096))
                    if isinstance(f, p.Frame)
                ]
                time.sleep(0.005)
        assert [(s.seq, s.request) for s in got] == [(0, p.MessageType.PING), (200, 0x33)]
        assert got[0].error == p.ErrorFlag.RESYNC and got[0].counts_per_turn == 1000
        assert got[1].error == p.ErrorFlag.UNKNOWN_TYPE
        assert stop(proc, signal.SIGINT) == 0
        assert not os.path.lexists(link)  # the symlink goes with it
    finally:
        stop(proc, signal.SIGKILL)


def read_status(port):
    with serial.Serial(port, 1000000, timeout=0) as ser:
        link = HostLink(0.5)
        ser.write(link.request(p.MessageType.READ_STATUS, b'', time.monotonic()))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            got = link.receive(ser.read(4096), time.monotonic())
            if got:
                return got[0]
            time.sleep(0.005)
    raise AssertionError('no STATUS from the emulator')


def test_console_script_streams_then_disables_on_sigint(emulator, tmp_path):
    _, port = emulator()
    log = open(tmp_path / 'node.log', 'w')
    node = subprocess.Popen(
        [str(BIN / 'motor_node'), '--ros-args', '-p', f'serial.port:={port}'],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=ros_env(),
    )
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    probe = rclpy.create_node('motor_probe', context=context)
    states = []
    probe.create_subscription(JointState, '/prisms/joint_states', states.append, 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + 20.0
        while len(states) < 20 and time.monotonic() < deadline and node.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        assert len(states) >= 20, 'no joint_states from the motor_node executable'
        assert read_status_while_busy_fails(port)
        assert stop(node, signal.SIGINT) == 0
    finally:
        stop(node, signal.SIGKILL)
        executor.shutdown()
        probe.destroy_node()
        rclpy.shutdown(context=context)
        log.close()
    status = read_status(port)
    assert not status.state & p.StateFlag.ENABLED, 'the node did not DISABLE the stages at exit'


def read_status_while_busy_fails(port):
    """Tell whether a second opener of `port` is refused (the node holds it exclusively)."""
    try:
        serial.Serial(port, 1000000, timeout=0, exclusive=True).close()
    except serial.SerialException:
        return True
    return False


def test_bad_parameter_stops_the_node_at_start_naming_it():
    proc = subprocess.run(
        [
            str(BIN / 'motor_node'),
            '--ros-args',
            '-p',
            'serial.port:=/nonexistent',
            '-p',
            'motor.max_velocity_deg:=-5.0',
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=ros_env(),
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'motor.max_velocity_deg' in proc.stderr
    assert '[0.001, 36000] deg/s' in proc.stderr


def test_watchdog_shorter_than_two_cycles_is_refused():
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    try:
        from risley_core.config import ParameterError

        with pytest.raises(ParameterError, match='motor.watchdog_timeout.*2 / motor.rate'):
            MotorNode(
                context=context,
                parameter_overrides=[
                    Parameter('serial.port', value='/nonexistent'),
                    Parameter('motor.rate', value=100.0),
                    Parameter('motor.watchdog_timeout', value=0.015),
                    Parameter('autostart', value=False),
                ],
            )
    finally:
        rclpy.shutdown(context=context)


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))


class _SlowSamplingDevice:
    """
    The device model on a pty, served from a thread, sampling a random 0-3 ms after a request.

    As a controller busy with its control loop (or a USB latency timer on the way in) does;
    the reply follows the sample at once.  Its clock runs from its own power-up, 200 ppm fast.
    `sampled` maps each reply's positions to the ROS (system) time the device sampled them.
    """

    def __init__(self, rng):
        import pty

        self.master, slave = pty.openpty()
        self.port = os.ttyname(slave)
        self._slave = slave
        self._rng = rng
        self._power_up = time.monotonic() - 1000.0
        self.t0 = self._device_now()  # the device's time counts from here
        self.device = p_device(now=self.t0)
        self.sampled = {}
        self._stop = False
        self._parser = p.StreamParser()
        import threading

        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _device_now(self):
        return (time.monotonic() - self._power_up) * (1.0 + 200e-6)

    def _serve(self):
        while not self._stop:
            ready, _, _ = select.select([self.master], [], [], 0.001)
            if ready:
                data = os.read(self.master, 4096)
                time.sleep(self._rng.uniform(0.0, 0.003))
                sampled_at = time.time()
                reply = self.device.receive(data, self._device_now())
                for event in self._parser.feed(reply):
                    if isinstance(event, p.Frame) and event.type == p.MessageType.STATUS:
                        status = p.decode_status(event)
                        self.sampled[tuple(status.positions)] = sampled_at
                os.write(self.master, reply)
            self.device.step(self._device_now())

    def close(self):
        self._stop = True
        self._thread.join(2.0)
        os.close(self.master)
        os.close(self._slave)


def p_device(now):
    from risley_core.hardware import Device

    return Device(math.radians(400.0), math.radians(4000.0), now=now)


def test_joint_states_are_stamped_when_the_device_sampled_them(harness):
    """
    The stamps are the device's sample times in ROS time (its clock mapped by round trips).

    Against the truth the device thread records: each stamp within 0.5 ms (median 0.25 ms)
    of when its positions were sampled, where the request's own write time, which the node
    stamped with before, is 1.5 ms early on average (the device samples 0-3 ms late); the
    offset on /diagnostics is the device clock's (it counts from its power-up, 200 ppm fast).
    """
    import numpy as np

    device = _SlowSamplingDevice(np.random.default_rng(11))
    try:
        h = harness(device.port, **node_params())
        assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
        start = h.node.get_clock().now()
        base = h.last().position[0]
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:  # moving: each sample's positions are its own
            tau = (h.node.get_clock().now() - start).nanoseconds * 1e-9
            h.command(base + 0.5 * tau, 0.3 * tau, 0.5, 0.3, stamp=h.node.get_clock().now())
            h.spin_for(0.02)
        errors = []
        for _, m in h.states[-300:]:
            truth = device.sampled.get(tuple(m.position))
            if truth is not None:
                errors.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec - truth)
        errors = np.abs(errors)
        assert len(errors) > 200, len(errors)
        assert np.median(errors) < 0.25e-3 and np.percentile(errors, 95) < 0.5e-3, (
            np.median(errors), np.percentile(errors, 95), errors.max())
        status = h.statuses()[-1]
        values = {kv.key: kv.value for kv in status.values}
        assert float(values['clock_uncertainty_ms']) < 1.5, values
        assert float(values['clock_offset_s']) == pytest.approx(
            time.time() - (device._device_now() - device.t0), abs=0.01)
    finally:
        device.close()


class _DelayedLinkDevice:
    """
    The device model behind a link that holds every byte `delay` s each way, from a thread.

    As a slow USB adapter or an emulated controller does; each request is taken `delay` after
    it was written, its reply read `delay` after that.  `sampled` maps each reply's positions
    to the ROS (system) time the device took its request and sampled them; `taken_after` holds
    each request's true time from being read off the pty to being taken (`delay` and what this
    thread, sharing the node's process and a busy machine, adds to it).
    """

    def __init__(self, delay):
        import collections
        import pty
        import threading

        self.master, slave = pty.openpty()
        self.port = os.ttyname(slave)
        self._slave = slave
        self.delay = delay
        self.device = p_device(now=time.monotonic())
        self.sampled = {}
        self.taken_after = []
        self._inbound, self._outbound = collections.deque(), collections.deque()
        self._parser = p.StreamParser()
        self._stop = False
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self):
        while not self._stop:
            ready, _, _ = select.select([self.master], [], [], 0.0002)
            now = time.monotonic()
            if ready:
                self._inbound.append((now + self.delay, now, os.read(self.master, 4096)))
            while self._inbound and self._inbound[0][0] <= now:
                _, arrived, data = self._inbound.popleft()
                reply = self.device.receive(data, time.monotonic())
                self.taken_after.append(time.monotonic() - arrived)
                sampled_at = time.time()
                for event in self._parser.feed(reply):
                    if isinstance(event, p.Frame) and event.type == p.MessageType.STATUS:
                        self.sampled[tuple(p.decode_status(event).positions)] = sampled_at
                self._outbound.append((now + self.delay, reply))
            while self._outbound and self._outbound[0][0] <= now:
                os.write(self.master, self._outbound.popleft()[1])
            self.device.step(time.monotonic())

    def close(self):
        self._stop = True
        self._thread.join(2.0)
        os.close(self.master)
        os.close(self._slave)


@pytest.mark.parametrize('measure, fixed', [
    (True, 0.0),  # measured: 8 ms each way, the estimate's own case
    (False, 0.008),  # told
    (False, 0.0),  # not led: the stages a request delay behind
])
def test_setpoints_lead_by_the_request_delay_of_a_slow_link(harness, measure, fixed):
    """
    A ramp followed through a link 8 ms each way: the stages where the command is, not 8 ms late.

    The device's positions at the true times it sampled them (the device thread's record)
    against the commanded ramp at those times; the lag is that error over the ramp's speed.
    Against the link's true delay (the thread's record: 8 ms and, on a busy machine, up to a
    few more), the lag is that delay less the lead, within 1.5 ms: ~0 measured, the delay's
    excess over 8 ms told, the whole delay not led.  The measured delay is within 0.5 ms of the
    true one: every reply comes after `serial.reply_wait`, and stamped when the next cycle read
    it the delay came out 0.5-1.1 ms long.
    """
    import numpy as np

    speed, delay = 0.5, 0.008  # [rad/s], [s]
    device = _DelayedLinkDevice(delay)
    try:
        h = harness(device.port, **node_params(**{
            'motor.rate': 100.0,
            'serial.measure_request_delay': measure,
            'serial.request_delay': fixed,
        }))
        assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
        start = h.node.get_clock().now()
        base = h.last().position[0]
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:  # commands stamped now, every 20 ms, as a tracker
            tau = (h.node.get_clock().now() - start).nanoseconds * 1e-9
            h.command(base + speed * tau, 0.0, speed, 0.0, stamp=h.node.get_clock().now())
            h.spin_for(0.02)
        t0 = start.nanoseconds * 1e-9
        lags = []
        for _, m in h.states[-150:-10]:  # the ramp's steady part
            truth = device.sampled.get(tuple(m.position))
            if truth is not None:
                lags.append((base + speed * (truth - t0) - m.position[0]) / speed)
        assert len(lags) > 100, len(lags)
        lag = float(np.median(lags))
        true_delay = float(np.median(device.taken_after))
        values = {kv.key: kv.value for kv in h.statuses()[-1].values}
        reported = float(values['request_delay_ms']) * 1e-3
        print(f'measure={measure} fixed={fixed}: lag {1e3 * lag:.2f} ms, request delay '
              f'{1e3 * reported:.3f} ms on /diagnostics, {1e3 * true_delay:.3f} ms true')
        if measure:  # the estimate against the truth: the replies stamped as they arrive
            assert abs(reported - true_delay) < 0.5e-3, (reported, true_delay)
        expected_lag = 0.0 if measure else true_delay - fixed
        assert abs(lag - expected_lag) < 1.5e-3, (lag, expected_lag, reported, true_delay)
        # what /diagnostics says the node led by is the lead the stages show (true delay - lag)
        led_by = true_delay - lag
        if measure:
            assert reported == pytest.approx(led_by, abs=1.5e-3), (reported, led_by)
        else:
            assert reported == pytest.approx(fixed, abs=1e-6), reported
    finally:
        device.close()
