"""
The prism-stage controller: serial protocol, host session and firmware model.

The serial protocol's bytes (`protocol`; the firmware writer's specification is
docs/protocol.md), the
host's session and setpoint shaping (`host`), and the controller's firmware model
behind the emulator (`device`).

May import `risley_core.control` (the servo law the device runs).
"""
