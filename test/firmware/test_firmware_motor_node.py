"""
The motor node drives the reference firmware's ARM image in QEMU; a second host is refused.

The node (in process, `motor_harness.Harness`) opens the image's USART1 pty as it opens a
USB-serial adapter: IDENTIFY until the image answers, the IDENTITY checked, CONFIGURE,
ENABLE, SETPOINTs at motor.rate; a command is followed to its angles on /prisms/joint_states.
A second motor node on the same port is refused by the first one's exclusive lock, as beside
the Python device (test/faults/test_serial_faults.py), and never drives the device.
"""

import math

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
import test_firmware_qemu as qemu_tests

pytestmark = [pytest.mark.graph, pytest.mark.slow]

image = qemu_tests.image  # the fixture that builds the image

PARAMS = {
    'motor.max_velocity_deg': 100.0,  # below the image's 150 deg/s
    'motor.max_acceleration_deg': 2000.0,
    'motor.reconnect_period': 0.2,
    'motor.rate': 50.0,  # [Hz] what QEMU keeps up with beside ROS nodes (test_firmware_graph.py)
    'serial.timeout': 0.2,  # [s] QEMU's replies are the PC's, not the chip's
}
COUNT = 2.0 * math.pi / 65536  # [rad] the image's COUNTS_PER_TURN


def test_the_motor_node_drives_the_image_and_a_second_host_is_refused(image, tmp_path, harness):
    qemu, log, pty = qemu_tests._boot(tmp_path)
    try:
        h = harness(pty, **PARAMS)
        # IDENTIFYs before USART1 is on are lost: the node retries until the image answers
        assert h.spin_until(lambda: len(h.states) >= 20, 20.0), (
            'no joint states from the image; QEMU log:\n' + log.read_text(errors='replace')
        )
        assert h.node._identity.device_id == qemu_tests.QEMU_DEVICE_ID
        assert h.node._identity.protocol_version == 2
        target = (0.3, -0.2)
        h.command(*target)

        def there():
            position = h.last().position
            return all(abs(a - b) <= 2 * COUNT for a, b in zip(position, target))

        assert h.spin_until(there, 10.0), f'stages at {h.last().position}, not at {target}'
        velocities = [abs(v) for _, m in h.states for v in m.velocity]
        assert max(velocities) <= math.radians(100.0) * (1 + 1e-9)

        second = harness(pty, **PARAMS)
        assert second.spin_until(lambda: second.statuses(DiagnosticStatus.ERROR), 3.0)
        assert 'exclusively lock' in second.statuses(DiagnosticStatus.ERROR)[-1].message
        assert second.node._identity is None
        # the first host still drives the image
        before = len(h.states)
        h.command(0.0, 0.0)
        assert h.spin_until(lambda: len(h.states) > before + 20, 5.0)
    finally:
        qemu.terminate()
        qemu.wait(timeout=10)
