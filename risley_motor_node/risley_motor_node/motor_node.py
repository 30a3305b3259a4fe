"""
The motor node, `motor`: drives the prism rotation stages over serial (hardware.protocol).

A lifecycle node with ros2_control hardware semantics: configure opens the port
(with an exclusive lock), checks the device's IDENTITY (protocol version; the
`serial.device_id` if set, and after a reconnect the unit seen first) and sends
CONFIGURE (limits, watchdog); activate sends ENABLE; each cycle (motor.rate)
takes the STATUS replies read since the last, writes the next SETPOINT and waits
(serial.reply_wait at most) for its reply; /prisms/joint_states is each newest reply, stamped
with the device time its encoders were sampled at, mapped to ROS time from the requests'
write times and the replies' arrival times (a thread reads the port and stamps what arrives:
`port_reader.PortReader`; `risley_core.hardware.RoundTripClock`; offset and uncertainty on
/diagnostics); deactivate
sends DISABLE;
`close()` (at exit) sends DISABLE and closes the port.  With `autostart` (default)
it walks configure -> activate by itself.  Topic names are node-relative (but
/diagnostics): a namespace moves them.

Commands (/prisms/command, risley_msgs/PrismCommand) are checked by
`risley_core.control.motion.CommandInput`: non-finite values, stamps in the future or older
than motor.command_timeout are rejected (counted, logged rate-limited), the
feed-forward is clamped to the velocity limit, and with no fresh command for
motor.command_timeout the stages decelerate to rest.  Angles are unwrapped against
the measured ones, so a command 2 pi k away never spins a full turn; each cycle the
command's reference (extrapolated along its feed-forward velocity) is followed by a
`SetpointShaper` inside the velocity and acceleration limits, and only that is
streamed.  The reference is taken for when the device will take the SETPOINT: the write time
plus the request delay (serial.measure_request_delay: the round trips' median write-to-sample
time, `RoundTripClock.request_delay`; else serial.request_delay), so a slow link (a USB
adapter, an emulator) does not leave the stages behind a moving command by velocity x delay.
A STATUS with values outside the documented ranges is never published.
The lifecycle is the state machine's own: a transition that cannot do its part fails
(configure without a valid device, activate without ENABLE).  One error path: a port
that fails while active (SerialException / OSError, or serial.max_missing_replies
replies in a row missing or invalid) is closed and reported ERROR on /diagnostics
with its name; deactivate then returns ERROR, on_error leaves the node unconfigured,
and every motor.reconnect_period s the node configures and activates again until the
device answers (visible as transitions on ~/transition_event), without a restart.
"""

from __future__ import annotations

import math
import sys
import time

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.time import Time
from risley_core.config import ParameterError
from risley_core.control import AxisLimits, CommandInput
from risley_core.hardware import HostLink, RoundTripClock, SetpointShaper
from risley_core.hardware import protocol as p
from risley_motor_node.parameters import SPECS
from risley_motor_node.port_reader import PortReader
from risley_msgs.msg import PrismCommand
from risley_ros.diagnostics import Diagnostics, ERROR, OK, Rejections, ThrottledLog, WARN
from risley_ros.node_main import run
from risley_ros.params import declare, serve_changes
from risley_ros.topics import (
    clock_seconds,
    COMMAND_SUB_QOS,
    joint_state,
    JOINT_STATE_PUB_QOS,
    stamp_seconds,
)
from sensor_msgs.msg import JointState
import serial

SUCCESS, FAILURE, ERROR_RETURN = (
    TransitionCallbackReturn.SUCCESS,
    TransitionCallbackReturn.FAILURE,
    TransitionCallbackReturn.ERROR,
)
DEVICE_FAULTS = (
    p.ErrorFlag.BAD_CRC | p.ErrorFlag.UNKNOWN_TYPE | p.ErrorFlag.BAD_LENGTH | p.ErrorFlag.BAD_VALUE
)


class LinkError(Exception):
    """The device does not answer as it should."""


class WrongDeviceError(LinkError):
    """Another device (or protocol) answers on the port: never drive it."""


class MotorNode(LifecycleNode):

    def __init__(self, **kwargs):
        super().__init__('motor', **kwargs)
        v = declare(self, SPECS)
        if v['motor.watchdog_timeout'] <= 2.0 / v['motor.rate']:
            raise ParameterError(
                f"parameter 'motor.watchdog_timeout' = {v['motor.watchdog_timeout']!r} "
                'is not allowed: '
                f'must be > 2 / motor.rate = {2.0 / v["motor.rate"]:g} s, or the watchdog trips '
                'between two setpoints'
            )
        # A quarter of the cycle at most: the commands and the rest wait while it waits.
        self._reply_wait = min(v['serial.reply_wait'], 0.25 / v['motor.rate'])
        if self._reply_wait < v['serial.reply_wait']:
            self.get_logger().info(
                f"serial.reply_wait = {v['serial.reply_wait']:g} s is more than a quarter of "
                f"the cycle at motor.rate = {v['motor.rate']:g} Hz: waiting "
                f'{self._reply_wait:g} s'
            )
        self._port = v['serial.port']
        self._required_device_id = v['serial.device_id']
        self._device_id = self._required_device_id  # required, or the first one seen
        self._baudrate = v['serial.baudrate']
        self._timeout = v['serial.timeout']
        self._max_missing = v['serial.max_missing_replies']
        self._measure_request_delay = bool(v['serial.measure_request_delay'])
        self._fixed_request_delay = v['serial.request_delay']
        self._reconnect_period = v['motor.reconnect_period']
        self._config = p.Configure(
            math.radians(v['motor.max_velocity_deg']),
            math.radians(v['motor.max_acceleration_deg']),
            v['motor.watchdog_timeout'],
        )
        self._shaper = SetpointShaper(
            AxisLimits(self._config.max_velocity, self._config.max_acceleration)
        )
        self._link = HostLink(self._timeout)
        self._serial: serial.Serial | None = None
        self._reader: PortReader | None = None  # stamps the replies as they arrive
        self._autostart = bool(v['autostart'])
        self._want_active = False  # activated and not deactivated by the user: reconnect to active
        self._fault: str | None = None
        self._status: p.Status | None = None
        self._identity: p.Identity | None = None
        self._commands = CommandInput(self._config.max_velocity, v['motor.command_timeout'])
        self._new_config: p.Configure | None = None  # limits set while running, not yet sent
        self._stopping_reported = True  # no command yet: nothing to report
        self._last_cycle: float | None = None
        self._last_reenable = -math.inf
        self._missing_reported = 0
        self._device_errors_reported = 0
        self._last_device_error = ''
        self._sent_at: dict[int, float] = {}  # SEQ -> when the request was written [ROS s]
        self._device_clock = RoundTripClock()
        self._published_time = -math.inf  # device time of the newest STATUS published
        self._published_stamp_ns = -1  # its stamp [ns of ROS time]; kept across reconnects
        self._values = v
        serve_changes(self, SPECS, v, self._apply, self._check_limits)
        self._closed = False
        self.counters = {
            'published': 0,
            'port_failures': 0,
            'reconnects': 0,
            'device_errors': 0,
            'watchdog_replies': 0,
            'wrong_device': 0,
            'stamps_behind': 0,
        }
        self._rejected = Rejections(self)
        self._log = ThrottledLog(self.get_logger(), period=2.0)

        self._diag = Diagnostics(self, hardware_id=self._port, period=0.5)
        self._pub = self.create_lifecycle_publisher(
            JointState, 'prisms/joint_states', JOINT_STATE_PUB_QOS
        )
        self.create_subscription(
            PrismCommand, 'prisms/command', self._on_command, COMMAND_SUB_QOS
        )
        self.create_timer(1.0 / v['motor.rate'], self._cycle)
        self.create_timer(self._reconnect_period, self._supervise)
        self.create_timer(0.5, self._report)
        self._supervise()

    # -- lifecycle (ros2_control hardware semantics) -------------------------------------
    # configure opens the port and checks the device, activate enables it; a transition
    # that cannot do its part fails.  A port lost while active goes through the error
    # transition (deactivate returns ERROR, on_error closes the port) to unconfigured,
    # and reconnecting is configure + activate again, each a visible transition.
    def _state(self) -> str:
        """
        Return the lifecycle state's label ("unconfigured", "inactive", "active", ...).

        Read from the state machine itself, as rclpy's own trigger_shutdown does.
        """
        return self._state_machine.current_state[1]

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._connect()
        except (serial.SerialException, OSError, LinkError) as exc:
            if isinstance(exc, WrongDeviceError):
                self.counters['wrong_device'] += 1
            self._fail(f'configure failed: {exc}')
            return FAILURE
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._commands.clear()  # start by holding the present position
        # None since activation is no timeout: warn only when a stream that ran goes stale
        # (after a reconnect the warning came 1 ms after going active, commands flowing).
        self._stopping_reported = True
        try:
            self._enable()
        except (serial.SerialException, OSError, LinkError) as exc:
            self._fail(f'activate failed: {exc}')
            return FAILURE
        self._want_active = True
        self.get_logger().info(f'active: streaming setpoints to {self._port}')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        result = super().on_deactivate(state)
        if self._serial is None:  # the port was lost while active: the error path
            return ERROR_RETURN
        self._want_active = False  # the user's deactivate: stay inactive
        self._disable()
        return result

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_port()
        self._fault = None
        self._want_active = False
        # A configure after cleanup may meet another unit on purpose (a swapped device).
        self._identity, self._device_id = None, self._required_device_id
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Handle a lost port: closed, reported; _supervise configures and activates again."""
        self._close_port()
        self._status = None
        return SUCCESS

    def close(self) -> None:
        """Stop the stages (DISABLE) and close the port; called once at exit."""
        if self._closed:
            return
        self._closed = True
        self._disable()
        self._close_port()

    # -- serial link --------------------------------------------------------------------
    def _connect(self) -> None:
        """Open the port, check the device (IDENTIFY) and configure it."""
        self._close_port()
        # 8N1, no flow control (docs/protocol.md); the lock keeps a second host off.
        self._serial = serial.Serial(
            self._port,
            self._baudrate,
            timeout=0,
            write_timeout=self._timeout,
            exclusive=True,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            xonxoff=False,
            rtscts=False,
        )
        self._link.reset()
        self._sent_at.clear()
        self._published_time = -math.inf  # the device may have restarted: its time from 0
        try:
            self._serial.reset_input_buffer()  # what an earlier session left on the line
            self._reader = PortReader(self._serial, self._now)
            self._identify()
            if self._new_config is not None:  # set while active, not sent before deactivation
                self._config, self._new_config = self._new_config, None
                limits = AxisLimits(self._config.max_velocity, self._config.max_acceleration)
                self._shaper.set_limits(limits)
                self._commands.max_velocity = limits.max_velocity
            status = self._transact(p.MessageType.CONFIGURE, p.configure_payload(self._config))
            if status.error & p.ErrorFlag.BAD_VALUE:
                raise LinkError('the device rejected CONFIGURE')
            if status.error & p.ErrorFlag.CLAMPED:
                self.get_logger().warning('the device clamped the configured limits to its maxima')
        except BaseException:
            self._close_port()
            raise
        if self._fault is not None:
            self.counters['reconnects'] += 1
            self.get_logger().info(f'serial port {self._port} is back')
        self._fault = None
        self._diag.set(OK, f'connected to {self._port}', port=self._port)
        self._diag.publish()

    def _identify(self) -> None:
        """Check with IDENTIFY: the right protocol, and the right unit (see `serial.device_id`)."""
        version = f'not a stage controller of protocol version {p.PROTOCOL_VERSION}'
        try:
            reply = self._transact(p.MessageType.IDENTIFY)
        except LinkError as exc:
            raise WrongDeviceError(f'no IDENTITY ({exc}): {version}') from None
        if not isinstance(reply, p.Identity):
            raise WrongDeviceError(
                f'IDENTIFY was answered by a STATUS ({p.describe_errors(reply.error)}): {version}'
            )
        if reply.protocol_version != p.PROTOCOL_VERSION:
            raise WrongDeviceError(
                f'the device speaks protocol version {reply.protocol_version}, this node '
                f'{p.PROTOCOL_VERSION}'
            )
        if self._device_id and reply.device_id != self._device_id:
            which = (
                '(serial.device_id)'
                if self._identity is None
                else '(the unit this node drove before the port was lost)'
            )
            raise WrongDeviceError(
                f'device_id {reply.device_id!r} answers, not {self._device_id!r} {which}'
            )
        if self._identity is None:
            hw = reply
            self.get_logger().info(
                f'{self._port}: {hw.device_id!r}, protocol {hw.protocol_version}, '
                f'{hw.counts_per_turn} counts/turn, hardware maxima '
                f'{math.degrees(hw.max_velocity):g} deg/s, '
                f'{math.degrees(hw.max_acceleration):g} deg/s^2'
            )
        self._identity = reply
        self._device_id = reply.device_id  # a reconnect must find the same unit

    def _enable(self) -> None:
        self._transact(p.MessageType.ENABLE)  # _on_status resets the shaper to the reply
        self._last_cycle = None

    def _disable(self) -> None:
        if self._serial is None:
            return
        try:
            self._transact(p.MessageType.DISABLE)
        except (serial.SerialException, OSError, LinkError) as exc:
            self.get_logger().warning(f'DISABLE not confirmed on {self._port}: {exc}')

    def _close_port(self) -> None:
        if self._reader is not None:
            self._reader.stop()
            self._reader = None
        if self._serial is not None:
            try:
                self._serial.close()
            except (serial.SerialException, OSError):
                pass
            self._serial = None

    def _write(self, kind: int, payload: bytes = b'', at: float | None = None) -> int:
        """Send a request, sent at monotonic time `at` (default: now); return its SEQ."""
        assert self._serial is not None
        frame = self._link.request(kind, payload, time.monotonic() if at is None else at)
        self._serial.write(frame)
        self._sent_at[frame[4]] = self._now()  # the write returned: on its way
        return frame[4]

    def _read(self) -> list[p.Status | p.Identity]:
        """Take what arrived; each reply's round trip ends when its bytes arrived."""
        assert self._reader is not None
        missing, invalid = self._link.missing, self._link.invalid
        replies: list[p.Status | p.Identity] = []
        chunks = self._reader.take()
        if not chunks:  # nothing came: the requests past the timeout still count as missing
            self._link.expire(time.monotonic())
        for received, mono, data in chunks:
            new = self._link.receive(data, mono)
            for reply in new:
                if isinstance(reply, p.Status):
                    sent = self._sent_at.pop(reply.seq, None)
                    if sent is not None and sent <= received:
                        self._device_clock.add(sent, reply.time, received)
                    self._on_status(reply)
            replies += new
        if self._link.missing > missing:
            self._log.warning(
                'status_missing',
                f'{self._link.missing} STATUS replies missing so far on {self._port}',
            )
        for _ in range(self._link.invalid - invalid):
            self._rejected(
                'device_reply', f'{self._link.last_invalid} (device fault; not published)'
            )
        return replies

    def _transact(
        self, kind: int, payload: bytes = b'', attempts: int = 3
    ) -> p.Status | p.Identity:
        """
        Write a request and wait (at most serial.timeout) for its reply.

        A request lost or damaged on the line is sent again (these requests are idempotent),
        up to `attempts` times in all, before the link counts as failed.
        """
        for _ in range(attempts):
            seq = self._write(kind, payload)
            deadline = time.monotonic() + self._timeout
            problem = f'no reply to {p.MessageType(kind).name} within {self._timeout:g} s'
            reply = None
            while reply is None and time.monotonic() <= deadline:
                reply = next((r for r in self._read() if r.seq == seq), None)
                if reply is None:
                    self._reader.wait(deadline - time.monotonic())
            if reply is not None:
                if not (
                    isinstance(reply, p.Status)
                    and reply.error & (p.ErrorFlag.BAD_CRC | p.ErrorFlag.BAD_LENGTH)
                ):
                    return reply
                damage = p.describe_errors(reply.error)
                problem = f'{p.MessageType(kind).name} arrived damaged ({damage})'
        raise LinkError(problem + (f' ({attempts} attempts)' if attempts > 1 else ''))

    def _fail(self, reason: str) -> None:
        """
        Close the port and report the reason (ERROR on /diagnostics, logged once per fault).

        _supervise retries while the node should run.
        """
        self._close_port()
        self._status = None
        retry = self._autostart or self._want_active
        message = f'serial port {self._port}: {reason}; ' + (
            f'reopening every {self._reconnect_period:g} s'
            if retry
            else 'configure again to retry'
        )
        if self._fault is None:
            self.counters['port_failures'] += 1
            self.get_logger().error(message)
        else:
            self._log.warning('port_failure', message, period=10.0)
        self._fault = reason
        self._diag.set(ERROR, message, port=self._port)
        self._diag.publish()

    def _supervise(self) -> None:
        """
        Configure and activate, every motor.reconnect_period, when the node should run.

        Only from unconfigured; it should run with autostart, or when active before a lost port.
        """
        if (
            self._closed
            or self._state() != 'unconfigured'
            or not (self._autostart or self._want_active)
        ):
            return
        if self.trigger_configure() == SUCCESS and self.trigger_activate() == SUCCESS:
            self._autostart = False

    # -- data path ----------------------------------------------------------------------
    def _on_command(self, msg: PrismCommand) -> None:
        measured = (
            self._status.positions
            if self._status is not None
            else (self._shaper.axes[0].position, self._shaper.axes[1].position)
        )
        try:
            clamped = self._commands.accept(
                (msg.prism1_angle, msg.prism2_angle),
                (msg.prism1_velocity, msg.prism2_velocity),
                stamp_seconds(msg.header.stamp),
                self._now(),
                measured,
            )
        except ValueError as exc:
            self._rejected('command', str(exc))
            return
        self._stopping_reported = False
        if msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
            self._rejected.note(
                'unstamped_commands',
                '/prisms/command stamped 0 (never set): taken as stamped on arrival',
            )
        if clamped:
            self._rejected.note(
                'clamped_commands',
                f'feed-forward ({msg.prism1_velocity:g}, '
                f'{msg.prism2_velocity:g}) rad/s clamped to motor.max_velocity_deg',
            )

    def _on_status(self, status: p.Status) -> None:
        self._status = status
        if status.request == p.MessageType.ENABLE:  # it holds where it is: stream from there
            self._shaper.reset(status.positions, status.velocities)
        if status.error & p.ErrorFlag.WATCHDOG:
            self.counters['watchdog_replies'] += 1
            self._shaper.reset(status.positions, status.velocities)
            self._log.warning('watchdog', 'device watchdog tripped: stages stopped')
        if status.error & DEVICE_FAULTS:
            self.counters['device_errors'] += 1
            self._last_device_error = p.describe_errors(status.error & DEVICE_FAULTS)
            self._log.warning('device_error', f'device reports {p.describe_errors(status.error)}')
        if (
            self._state() == 'active'
            and not status.state & p.StateFlag.ENABLED
            and status.request == p.MessageType.SETPOINT
            and self._serial is not None
        ):
            now = time.monotonic()  # the device lost power or was reset: enable it again
            if now - self._last_reenable > self._reconnect_period:
                self._last_reenable = now
                self.get_logger().warning('device is not enabled: sending CONFIGURE and ENABLE')
                self._write(p.MessageType.CONFIGURE, p.configure_payload(self._config))
                self._write(p.MessageType.ENABLE)

    def _check_limits(self, values: dict) -> None:
        """Refuse limits above the hardware maxima the device reported (IDENTITY)."""
        hw = self._identity
        if hw is None:  # not connected yet: the device clamps at CONFIGURE, and it is said
            return
        for name, limit, unit in (
            ('motor.max_velocity_deg', hw.max_velocity, 'deg/s'),
            ('motor.max_acceleration_deg', hw.max_acceleration, 'deg/s^2'),
        ):
            if math.radians(values[name]) > limit * (1 + 1e-12):
                raise ParameterError(
                    f"parameter '{name}' = {values[name]!r} is not allowed: must be <= "
                    f'{math.degrees(limit):g} {unit}, the maximum of {hw.device_id!r}'
                )

    def _apply(self, changes: dict) -> None:
        """
        Take limits and the command timeout set while running (`serve_changes`).

        New limits go to the device by CONFIGURE in the control cycle (`_follow_new_limits`);
        without a connection they are the ones the next configure sends.
        """
        v = self._values
        self._commands.command_timeout = v['motor.command_timeout']
        config = p.Configure(
            math.radians(v['motor.max_velocity_deg']),
            math.radians(v['motor.max_acceleration_deg']),
            self._config.watchdog_timeout,
        )
        if config == self._config:
            return
        if self._serial is None or self._state() != 'active':
            self._config, self._new_config = config, None
            self._shaper.set_limits(AxisLimits(config.max_velocity, config.max_acceleration))
            self._commands.max_velocity = config.max_velocity
        else:
            self._new_config = config

    def _follow_new_limits(self) -> None:
        """
        Move the stream and the device to the limits set while running, inside both.

        The stream keeps to the lower of the old and new limits until its speed is within the
        new velocity limit; then CONFIGURE goes out ahead of the next SETPOINT (the device
        takes requests in order), and the stream follows the new limits.
        """
        old, new = self._config, self._new_config
        both = AxisLimits(
            min(old.max_velocity, new.max_velocity),
            min(old.max_acceleration, new.max_acceleration),
        )
        self._commands.max_velocity = both.max_velocity
        if self._shaper.speed > new.max_velocity:
            self._shaper.set_limits(both)  # brake at the acceleration limit first
            return
        self._write(p.MessageType.CONFIGURE, p.configure_payload(new))
        self._config, self._new_config = new, None
        self._shaper.set_limits(AxisLimits(new.max_velocity, new.max_acceleration))
        self._commands.max_velocity = new.max_velocity
        self.get_logger().info(
            f'limits {math.degrees(new.max_velocity):g} deg/s, '
            f'{math.degrees(new.max_acceleration):g} deg/s^2 sent to the device'
        )

    def _now(self) -> float:
        return clock_seconds(self)

    def _cycle(self) -> None:
        if self._serial is None or self._state() != 'active':
            return
        try:
            statuses = [r for r in self._read() if isinstance(r, p.Status)]  # read ...
            if self._link.consecutive_missing >= self._max_missing:
                what = (
                    f'missing or invalid (last: {self._link.last_invalid})'
                    if self._link.invalid
                    else 'missing'
                )
                raise LinkError(f'{self._link.consecutive_missing} STATUS replies {what} in a row')
            if statuses:  # replies that came after the last cycle's wait
                self._publish(statuses[-1])
            now = self._now()
            # One monotonic time for the shaper's step and the request, so the streamed
            # steps keep to max velocity over the times the requests carry.
            if self._new_config is not None:
                self._follow_new_limits()
            mono = time.monotonic()
            setpoint = self._next_setpoint(now, mono)
            payload = p.setpoint_payload(setpoint)
            seq = self._write(p.MessageType.SETPOINT, payload, at=mono)  # ... then write
            if self._reply_wait > 0.0:
                replies = self._await_reply(seq, self._reply_wait)
                if replies:
                    self._publish(replies[-1])
        except serial.SerialTimeoutException as exc:
            self._log.warning('write_timeout', f'write to {self._port} timed out: {exc}')
        except (serial.SerialException, OSError, LinkError) as exc:
            self._fail(str(exc))
            self.trigger_deactivate()  # ERROR: on_error, then unconfigured until _supervise

    def _next_setpoint(self, now: float, mono: float) -> p.Setpoint:
        dt = 0.0 if self._last_cycle is None else mono - self._last_cycle
        self._last_cycle = mono
        refs = self._commands.references(now)
        if refs is None:  # no fresh command: decelerate to rest inside the limits
            if not self._stopping_reported:
                self._stopping_reported = True
                self.get_logger().warning(
                    f'no fresh /prisms/command for motor.command_timeout = '
                    f'{self._commands.command_timeout:g} s: decelerating the stages to rest'
                )
            return self._shaper.step(dt, None)
        applied = now + self._request_delay()
        (t1, f1), (t2, f2) = refs[0].at(applied), refs[1].at(applied)
        return self._shaper.step(dt, (t1, t2), (f1, f2))

    def _request_delay(self) -> float:
        """How long [s] the next SETPOINT will take to reach the device."""
        if not self._measure_request_delay:
            return self._fixed_request_delay
        measured = self._device_clock.request_delay
        # A reply later than serial.timeout counts as missing: no delay beyond it is believed.
        return 0.0 if measured is None else min(max(measured, 0.0), self._timeout)

    def _await_reply(self, seq: int, wait: float) -> list[p.Status]:
        """Read until the reply to `seq` came or `wait` s passed; return the STATUS read."""
        deadline = time.monotonic() + wait
        statuses: list[p.Status] = []
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return statuses
            self._reader.wait(remaining)
            read = [r for r in self._read() if isinstance(r, p.Status)]
            statuses += read
            if any(r.seq == seq for r in read):
                return statuses

    def _publish(self, status: p.Status) -> None:
        """
        Publish a STATUS newer than the last, stamped with its device time in ROS time.

        The stamps increase strictly: a sample the device took at the time of the last (two
        requests taken at once) is the same sample, and one whose stamp would not be after the
        last published (the clock's offset stepped back by more than the samples' spacing) is
        counted (`stamps_behind`) and not published, so that no subscriber meets joint states
        out of order.
        """
        if status.time <= self._published_time:
            return
        self._published_time = status.time
        host = self._device_clock.to_host(status.time)
        stamp_ns = round((self._now() if host is None else host) * 1e9)
        if stamp_ns <= self._published_stamp_ns:
            self.counters['stamps_behind'] += 1
            self._log.warning(
                'stamps_behind',
                f'a STATUS stamped {(self._published_stamp_ns - stamp_ns) * 1e-9:.4f} s before '
                f"the last published (the device clock's offset stepped back): not published "
                f'({self.counters["stamps_behind"]} in all)',
            )
            return
        self._published_stamp_ns = stamp_ns
        stamp = Time(nanoseconds=stamp_ns)
        self._pub.publish(joint_state(stamp.to_msg(), status.positions, status.velocities))
        self.counters['published'] += 1

    def _report(self) -> None:
        link = self._link
        state = self._state()
        values = dict(
            port=self._port,
            device_id=self._device_id,
            lifecycle_state=state,
            replies=link.replies,
            missing_replies=link.missing,
            invalid_replies=link.invalid,
            commands=self._commands.accepted,
            command_timeouts=self._commands.timeouts,
            clock_offset_s=_rounded(self._device_clock.offset, 6),
            clock_uncertainty_ms=_rounded(self._device_clock.uncertainty, 3, 1e3),
            clock_restarts=self._device_clock.restarts,
            request_delay_ms=_rounded(self._request_delay(), 3, 1e3),
            **self.counters,
            **self._rejected.as_values(),
        )
        new_missing, self._missing_reported = link.missing - self._missing_reported, link.missing
        errors = self.counters['device_errors']
        new_errors, self._device_errors_reported = errors - self._device_errors_reported, errors
        if self._fault is not None:
            self._diag.set(ERROR, self._diag.message, **values)
        elif new_missing and state == 'active':
            self._diag.set(WARN, f'{self._port}: {new_missing} STATUS replies missing', **values)
        elif new_errors:
            self._diag.set(
                WARN,
                f'{self._port}: the device reported {new_errors} faults '
                f'({self._last_device_error})',
                **values,
            )
        elif self._status is not None and self._status.error & p.ErrorFlag.WATCHDOG:
            self._diag.set(
                WARN, f'{self._port}: device watchdog tripped, stages stopped', **values
            )
        elif state == 'active' and self._commands.stale and self._commands.accepted:
            self._diag.set(
                WARN, f'{self._port}: no fresh /prisms/command, stages stopped', **values
            )
        elif state == 'active':
            self._diag.set(OK, f'streaming setpoints to {self._port}', **values)
        else:
            self._diag.set(OK, f'{state} ({self._port})', **values)


def _rounded(value: float | None, digits: int, scale: float = 1.0) -> str:
    return '' if value is None else f'{value * scale:.{digits}f}'


def main(argv=None) -> int:
    return run(MotorNode, argv)


if __name__ == '__main__':
    sys.exit(main())
