"""
The serial link under attack: a relay that damages bytes, and devices that answer wrongly.

The motor node runs in-process (motor_harness.Harness); the device is risley_core's firmware model
on a pty (faultlib.FakeDevice), so what it executed can be compared with what the host really sent.

Each case asserts its outcome with a figure (frames accepted damaged = 0, time to
detect, time to recover) and records it (suite.record_figure).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from faultlib import FakeDevice, frames_in, Relay
import pytest
from risley_core.hardware import protocol as p
from suite import record_figure

pytestmark = pytest.mark.graph

RATE = 200.0
PARAMS = {
    'motor.max_velocity_deg': 100.0,
    'motor.max_acceleration_deg': 2000.0,
    'motor.reconnect_period': 0.2,
    'motor.rate': RATE,
}


@pytest.fixture
def devices(tmp_path):
    made = []

    def make(name='dev', **kwargs):
        d = FakeDevice(str(tmp_path / name), **kwargs)
        made.append(d)
        return d

    yield make
    for d in made:
        d.close()


@pytest.fixture
def relays():
    made = []

    def make(link, device_path):
        r = Relay(str(link), device_path)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def accepted_replies(node):
    """Spy on the host link: every reply it accepts."""
    got = []
    receive = node._link.receive

    def spy(data, now):
        replies = receive(data, now)
        got.extend(replies)
        return replies

    node._link.receive = spy
    return got


def stream_sine(h, seconds, amplitude=0.6, omega=2.0):
    """Command a moving reference for `seconds`, as a tracker would at 30 Hz."""
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        tau = time.monotonic() - start
        h.command(
            amplitude * math.sin(omega * tau),
            -amplitude * math.sin(omega * tau),
            amplitude * omega * math.cos(omega * tau),
            -amplitude * omega * math.cos(omega * tau),
            stamp=h.node.get_clock().now(),
        )
        h.spin_for(1 / 30)


def check_no_damage_accepted(relay, device, accepted):
    """
    Find the STATUS frames the host accepted and SETPOINTs the device executed that were damaged.

    Every STATUS the host accepted should be one the device sent; every SETPOINT the device
    executed one the host sent.  Returns (accepted statuses, damaged statuses, damaged
    setpoints).
    """
    # Each list is read before the log it is checked against: the link still runs, and a
    # frame sent after the log was read is no damage (a setpoint executed between the two
    # reads once failed the check).
    statuses = [r for r in accepted if isinstance(r, p.Status)]
    sent_status = {(f.seq, f.payload) for f in frames_in(relay.from_device, p.MessageType.STATUS)}
    bad_status = [s for s in statuses if (s.seq, _status_payload(s)) not in sent_status]
    executed = list(device.executed)
    sent_setpoints = {
        p.decode_setpoint(f.payload) for f in frames_in(relay.from_host, p.MessageType.SETPOINT)
    }
    bad_setpoints = [sp for sp in executed if sp not in sent_setpoints]
    return statuses, bad_status, bad_setpoints


def first_error_after(h, t0):
    return min(
        t
        for t, array in h.diagnostics
        for s in array.status
        if t > t0 and s.name == 'motor' and s.level == DiagnosticStatus.ERROR
    )


def _status_payload(s):
    return p.decode_frame(p.encode_status(s)).payload


@pytest.mark.parametrize(
    'case, to_device, to_host',
    [
        ('bit_errors_1e-3', {'bit_error_rate': 1e-3}, {'bit_error_rate': 1e-3}),
        (
            'garbage_fake_headers_drops',
            {'garbage_rate': 0.2, 'fake_header_rate': 0.2, 'drop_rate': 0.05},
            {'garbage_rate': 0.2, 'fake_header_rate': 0.2, 'drop_rate': 0.05},
        ),
    ],
)
def test_relay_damage_never_reaches_either_end(
    tmp_path, devices, relays, harness, case, to_device, to_host
):
    device = devices()
    relay = relays(tmp_path / 'relay', device.link)
    for key, value in to_device.items():
        setattr(relay.to_device, key, value)
    h = harness(str(tmp_path / 'relay'), **PARAMS)
    accepted = accepted_replies(h.node)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0), 'no joint states through the relay'
    for key, value in to_host.items():  # the handshake passed undamaged; now both ways
        setattr(relay.to_host, key, value)
    stream_sine(h, 4.0)
    statuses, bad_status, bad_setpoints = check_no_damage_accepted(relay, device, accepted)
    published = [m for _, m in h.states]
    assert all(math.isfinite(x) for m in published for x in [*m.position, *m.velocity])
    link = h.node._link
    record_figure(
        f'serial_relay_{case}',
        statuses_accepted=len(statuses),
        damaged_accepted=len(bad_status),
        setpoints_executed=len(device.executed),
        damaged_executed=len(bad_setpoints),
        host_bad_crc=link.parser.bad_crc,
        host_bad_length=link.parser.bad_length,
        device_rejected=device.device.parser.bad_crc + device.device.parser.bad_length,
        missing_replies=link.missing,
        port_failures=h.node.counters['port_failures'],
    )
    assert not bad_status and not bad_setpoints
    assert len(statuses) > 200 and len(device.executed) > 200  # and the link did carry the traffic
    assert link.parser.bad_crc + link.parser.bad_length > 10  # the damage was real


def test_relay_silence_is_detected_then_recovered(tmp_path, devices, relays, harness):
    device = devices()
    relay = relays(tmp_path / 'relay', device.link)
    h = harness(str(tmp_path / 'relay'), **PARAMS, **{'serial.max_missing_replies': 20})
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    t0 = time.monotonic()
    relay.to_host.silent = relay.to_device.silent = True
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR, t0), 3.0)
    detect = first_error_after(h, t0) - t0
    h.spin_for(1.0)
    t1 = time.monotonic()
    relay.to_host.silent = relay.to_device.silent = False
    assert h.spin_until(lambda: len(h.states_after(t1)) >= 5, 5.0), 'no recovery after the silence'
    recover = next(t for t, _ in h.states if t > t1) - t1
    record_figure(
        'serial_silence',
        time_to_detect_s=detect,
        time_to_recover_s=recover,
        reconnects=h.node.counters['reconnects'],
    )
    # 20 missing replies at 200 Hz and the reply timeout: 0.15 s.  Measured 0.152-0.158 s in
    # four of five runs on a machine loaded by other work (load average 5 on 2 cores), 0.329 s
    # in one (the control cycle late): bound the mean + 3 sd of the five, 0.42 s.
    assert detect < 0.42 and h.node.counters['reconnects'] == 1
    # The next attempt within one reconnect period (0.2 s), then the handshake (measured
    # 0.01-0.06 s): bound the period and twice the slowest handshake measured.
    assert recover < PARAMS['motor.reconnect_period'] + 2 * 0.06


def test_device_error_flags_refuse_configure_and_never_enable(devices, harness):
    device = devices()
    device.faults.error_flags = p.ErrorFlag.BAD_VALUE
    t0 = time.monotonic()
    h = harness(device.link, **PARAMS)
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR), 3.0)
    detect = time.monotonic() - t0
    # From the node's start: measured 0.25-0.39 s on a loaded machine; bound twice the slowest.
    assert detect < 0.8, detect
    h.spin_for(0.5)
    assert 'rejected CONFIGURE' in h.statuses(DiagnosticStatus.ERROR)[-1].message
    assert device.requests.get(p.MessageType.ENABLE, 0) == 0
    assert not device.executed and not h.states
    record_figure('device_error_flags', time_to_detect_s=detect, enables=0, setpoints_executed=0)


def test_device_warning_flags_while_streaming_are_counted(devices, harness):
    device = devices()
    h = harness(device.link, **PARAMS)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    device.faults.error_flags = p.ErrorFlag.BAD_CRC | p.ErrorFlag.UNKNOWN_TYPE  # a confused device
    h.spin_for(0.5)
    errors = h.node.counters['device_errors']
    assert errors > 50
    assert h.spin_until(
        lambda: h.statuses(DiagnosticStatus.WARN) or h.statuses(DiagnosticStatus.ERROR), 2.0
    )
    record_figure('device_fault_flags_streaming', device_errors_counted=errors)


def test_late_device_connects_only_with_a_longer_reply_timeout(devices, harness):
    device = devices()
    device.faults.delay = 0.08  # an 80 ms device: outside the documented 5 ms
    h = harness(device.link, **PARAMS)
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR), 3.0)
    assert 'no reply to IDENTIFY within 0.05 s' in h.statuses(DiagnosticStatus.ERROR)[-1].message
    assert not h.states and device.requests.get(p.MessageType.ENABLE, 0) == 0
    slow = devices('slow')
    slow.faults.delay = 0.08
    t0 = time.monotonic()
    h2 = harness(slow.link, **PARAMS, **{'serial.timeout': 0.2, 'motor.watchdog_timeout': 0.5})
    assert h2.spin_until(lambda: len(h2.states) >= 10, 10.0), (
        'no joint states with serial.timeout 0.2 s'
    )
    connected = time.monotonic() - t0
    record_figure(
        'device_late_80ms',
        connects_with_timeout_0_05=False,
        connects_with_timeout_0_2=True,
        time_to_connect_s=connected,
    )
    # From the node's start to its tenth joint state: measured 0.45-0.51 s; bound 2x.
    assert connected < 1.0, connected


def test_wrong_seq_replies_are_never_taken(devices, harness):
    device = devices()
    device.faults.seq_offset = 1
    h = harness(device.link, **PARAMS)
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR), 3.0)
    h.spin_for(0.5)
    assert not h.states and not device.executed
    assert device.requests.get(p.MessageType.ENABLE, 0) == 0
    assert h.node._link.unmatched > 0 and h.node._link.replies == 0
    record_figure('device_wrong_seq', replies_accepted=0, unmatched=h.node._link.unmatched)


@pytest.mark.parametrize(
    'values', [(math.nan, 0.0), (math.inf, 0.0), (1e300, 0.0)], ids=['nan', 'inf', '1e300']
)
def test_implausible_positions_are_never_published(devices, harness, values):
    device = devices()
    h = harness(device.link, **PARAMS, **{'serial.max_missing_replies': 10})
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    n = len(h.states)
    t0 = time.monotonic()
    device.faults.positions = values
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR, t0), 3.0)
    detect = first_error_after(h, t0) - t0
    message = h.statuses(DiagnosticStatus.ERROR, t0)[0].message
    assert 'invalid' in message and 'position1' in message, message
    bad = [m for _, m in h.states[n:] if not all(abs(x) < 1e6 for x in [*m.position, *m.velocity])]
    device.faults.positions = None
    t1 = time.monotonic()
    assert h.spin_until(lambda: len(h.states_after(t1)) >= 10, 5.0), (
        'no recovery once the values are sane'
    )
    recover = next(t for t, _ in h.states if t > t1) - t1
    record_figure(
        f'device_positions_{values[0]}',
        published_implausible=len(bad),
        time_to_detect_s=detect,
        time_to_recover_s=recover,
        invalid_replies=h.node._link.invalid,
    )
    assert not bad and h.node._link.invalid >= 10
    # 10 invalid replies at 200 Hz: 0.05 s.  Measured 0.048-0.21 s over five runs of each kind
    # on a loaded machine (mean + 3 sd 0.32 s); bound twice the slowest.
    assert detect < 0.42, detect
    # As after a silence: the next attempt within a reconnect period (measured 0.015-0.208 s),
    # then the handshake.
    assert recover < PARAMS['motor.reconnect_period'] + 2 * 0.06, recover


@pytest.mark.parametrize(
    'identify, why',
    [
        ('silent', 'no IDENTITY'),
        ('status', 'answered by a STATUS'),
        ('version', 'protocol version 1'),
    ],
)
def test_device_without_a_valid_identity_is_refused(devices, harness, identify, why):
    device = devices()
    device.faults.identify = identify
    h = harness(device.link, **PARAMS)
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR), 3.0)
    h.spin_for(0.3)
    assert why in h.statuses(DiagnosticStatus.ERROR)[-1].message
    assert device.requests.get(p.MessageType.CONFIGURE, 0) == 0
    assert device.requests.get(p.MessageType.ENABLE, 0) == 0
    record_figure(f'device_identity_{identify}', configures=0, enables=0)


def test_configured_device_id_must_answer(devices, harness):
    device = devices(device_id='acme RS-2 SN00002')
    h = harness(device.link, **PARAMS, **{'serial.device_id': 'acme RS-2 SN00001'})
    assert h.spin_until(lambda: h.statuses(DiagnosticStatus.ERROR), 3.0)
    message = h.statuses(DiagnosticStatus.ERROR)[-1].message
    assert "'acme RS-2 SN00002' answers, not 'acme RS-2 SN00001'" in message
    assert device.requests.get(p.MessageType.ENABLE, 0) == 0 and not device.executed


def test_another_device_behind_the_same_path_is_never_driven(tmp_path, devices, harness):
    """
    Check that another device behind the same path is never driven.

    The device goes; another program's device appears at the same path: the node refuses it (it
    drove another unit before), and takes the first one back.
    """
    first = devices('port', device_id='stage A')
    h = harness(first.link, **PARAMS)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    h.command(0.3, 0.3)
    h.spin_for(0.3)
    first.close()
    t0 = time.monotonic()
    other = devices('port', device_id='stage B')  # the same path, another unit
    assert h.spin_until(lambda: h.node.counters['wrong_device'] >= 2, 5.0)
    h.spin_for(0.5)
    assert other.requests.get(p.MessageType.IDENTIFY, 0) >= 2
    assert other.requests.get(p.MessageType.CONFIGURE, 0) == 0
    assert other.requests.get(p.MessageType.ENABLE, 0) == 0
    assert not other.executed
    refused = time.monotonic() - t0
    other.close()
    back = devices('port', device_id='stage A')
    assert h.spin_until(lambda: back.executed, 5.0), 'the first unit was not taken back'
    record_figure(
        'device_swapped_behind_path',
        other_unit_setpoints=len(other.executed),
        other_unit_enables=0,
        wrong_device_refusals=h.node.counters['wrong_device'],
        watched_s=refused,
    )


def test_a_second_motor_node_cannot_open_a_port_in_use(devices, harness):
    device = devices()
    h = harness(device.link, **PARAMS)
    assert h.spin_until(lambda: len(h.states) >= 10, 10.0)
    second = harness(device.link, **PARAMS)
    assert second.spin_until(lambda: second.statuses(DiagnosticStatus.ERROR), 3.0)
    assert 'exclusively lock' in second.statuses(DiagnosticStatus.ERROR)[-1].message
    assert second.node._identity is None
    record_figure('port_exclusive_lock', second_host_refused=True)


def transitions(h):
    """(start, goal) labels of every lifecycle transition of the motor node, from now on."""
    from lifecycle_msgs.msg import TransitionEvent

    seen = []
    h.probe.create_subscription(
        TransitionEvent,
        '/motor/transition_event',
        lambda m: seen.append((m.start_state.label, m.goal_state.label)),
        100,
    )
    return seen


def test_activate_fails_when_the_device_does_not_enable(devices, harness):
    from rclpy.lifecycle import TransitionCallbackReturn as R

    device = devices()
    device.faults.damaged = frozenset({p.MessageType.ENABLE})
    h = harness(device.link, **PARAMS, autostart=False)
    assert h.node.trigger_configure() == R.SUCCESS
    assert h.node.trigger_activate() == R.FAILURE
    assert h.node._state() == 'inactive' and not device.device.enabled
    h.spin_for(0.5)
    assert not h.states and not device.executed  # nothing streamed, nothing published
    assert (
        'activate failed: ENABLE arrived damaged' in h.statuses(DiagnosticStatus.ERROR)[-1].message
    )


def test_a_lost_port_goes_through_the_error_transition_and_back(
    tmp_path, devices, harness, capfd
):
    device = devices('port', device_id='stage A')
    h = harness(device.link, **PARAMS)
    seen = transitions(h)
    assert h.spin_until(lambda: len(h.states) >= 20, 10.0)
    h.command(0.0, 0.0)  # held: re-sent, a stream that never stops
    h.spin_for(0.3)
    device.close()  # unplugged
    assert h.spin_until(lambda: ('errorprocessing', 'unconfigured') in seen, 3.0), seen
    assert h.node._state() == 'unconfigured'
    lost_at = len(seen)
    devices('port', device_id='stage A')  # plugged in again
    assert h.spin_until(lambda: h.node._state() == 'active', 5.0), seen
    assert h.spin_until(lambda: ('activating', 'active') in seen[lost_at:], 2.0), (
        seen
    )  # events arrive
    assert ('active', 'deactivating') in seen[:lost_at] and (
        'deactivating',
        'errorprocessing',
    ) in seen
    assert ('unconfigured', 'configuring') in seen[lost_at:] and (
        'inactive',
        'activating',
    ) in seen[lost_at:]
    assert h.node.counters['reconnects'] == 1
    t = time.monotonic()
    assert h.spin_until(lambda: len(h.states_after(t)) >= 10, 5.0)
    # Commands flowed all along: going active again is no command timeout to warn of.
    assert 'no fresh /prisms/command' not in capfd.readouterr().err
    record_figure(
        'motor_node_lifecycle_on_lost_port',
        transitions=len(seen),
        path='active -> errorprocessing -> unconfigured -> configuring -> activating -> active',
    )
