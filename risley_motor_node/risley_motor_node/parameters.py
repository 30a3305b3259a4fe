"""The motor node's parameters: docs/nodes/motor.md is generated from `SPECS`."""

from __future__ import annotations

from risley_core.config import (
    COMMAND_TIMEOUT_SPEC,
    MAX_ACCELERATION_SPEC,
    MAX_VELOCITY_SPEC,
    ParamSpec,
)

SPECS = (
    ParamSpec(
        'serial.port',
        '/dev/ttyUSB0',
        'serial device of the stage controller (prefer a '
        'stable path such as /dev/serial/by-id/...)',
    ),
    ParamSpec(
        'serial.device_id',
        '',
        'device_id the controller must report in its IDENTITY (empty: '
        'any, but after a reconnect always the unit seen first)',
    ),
    ParamSpec('serial.baudrate', 1000000, 'serial baud rate', 'baud', 1200, 12000000),
    ParamSpec(
        'serial.timeout',
        0.05,
        'time a STATUS reply may take before it counts as missing',
        's',
        0.001,
        1.0,
    ),
    ParamSpec(
        'serial.reply_wait',
        0.002,
        "how long a cycle waits for its SETPOINT's reply, to publish it at once (0: it is "
        'published at the next cycle; stamped when it arrived either way); at most a quarter '
        'of the cycle is waited',
        's',
        0.0,
        0.05,
    ),
    ParamSpec(
        'serial.measure_request_delay',
        False,
        'lead each SETPOINT by the median time from a write to the device sampling, measured '
        'from the round trips: half the round trip, right on a link as fast each way (native '
        'USB, an emulator), too long behind a USB adapter whose latency timer holds the '
        'replies; false: by serial.request_delay',
    ),
    ParamSpec(
        'serial.request_delay',
        0.0,
        'time from writing a SETPOINT to the device taking it, which each setpoint leads by '
        'when serial.measure_request_delay is false (for a link slower one way, e.g. a USB '
        "adapter's latency timer on the replies)",
        's',
        0.0,
        0.05,
    ),
    ParamSpec(
        'serial.max_missing_replies',
        20,
        'replies missing in a row after which the port counts as lost and is reopened',
        '',
        1,
        100000,
    ),
    ParamSpec(
        'motor.rate', 200.0, 'control cycle and /prisms/joint_states rate', 'Hz', 1.0, 1000.0
    ),
    MAX_VELOCITY_SPEC,
    MAX_ACCELERATION_SPEC,
    ParamSpec(
        'motor.watchdog_timeout',
        0.2,
        'the device stops the stages when no setpoint came for '
        'this long (must be > 2 / motor.rate)',
        's',
        0.002,
        10.0,
    ),
    COMMAND_TIMEOUT_SPEC,
    ParamSpec(
        'motor.reconnect_period', 1.0, 'period of attempts to reopen a lost port', 's', 0.05, 60.0
    ),
    ParamSpec(
        'autostart', True, 'walk configure -> activate at start, so that `ros2 run` just works'
    ),
)
