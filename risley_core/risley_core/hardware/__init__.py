"""
The prism-stage controller: serial protocol, host session and firmware model.

The serial protocol's bytes (`protocol`; the firmware writer's specification is
docs/protocol.md), the host's session and setpoint shaping (`host`), the device's clock on
the host's (`clock`), and the controller's firmware model behind the emulator (`device`).
The protocol is used as a namespace (``from risley_core.hardware import protocol as p``;
``p.encode_ping(0)``); its vocabulary and the other public names are imported from here too
(``from risley_core.hardware import Device, MessageType``).

May import `risley_core.control` (the servo law the device runs).
"""

from risley_core.hardware.clock import RoundTripClock
from risley_core.hardware.device import DEFAULT_COUNTS_PER_TURN, Device
from risley_core.hardware.host import HostLink, SetpointShaper
import risley_core.hardware.protocol as protocol
from risley_core.hardware.protocol import (
    ErrorFlag,
    MessageType,
    PROTOCOL_VERSION,
    ProtocolError,
    StateFlag,
)

__all__ = [
    'protocol',
    'MessageType',
    'ErrorFlag',
    'StateFlag',
    'ProtocolError',
    'PROTOCOL_VERSION',
    'Device',
    'DEFAULT_COUNTS_PER_TURN',
    'HostLink',
    'SetpointShaper',
    'RoundTripClock',
]
