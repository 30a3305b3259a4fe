#!/usr/bin/env python3
"""
Print the figures of docs/running.md#more-than-one-machine: bandwidth, clock offset error.

    . ./env.sh && python scripts/network_budget.py [--config config/risley.yaml]

Bandwidth: each topic's message serialized by rclpy (CDR, as it goes on the wire, without the
RTPS headers) at the rate the parameter file gives it.  Clock offset: the pixel error of a
target centred in the image when the prism angles the tracker takes for the exposure are off
by what one millisecond at the stages' top speed turns them (`motor.max_velocity_deg`).
"""

import argparse
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def bandwidth(params: dict) -> None:
    """Print the serialized size, rate and bandwidth of each topic between the machines."""
    from rclpy.serialization import serialize_message
    from risley_msgs.msg import PrismCommand, TrackerObservation
    from sensor_msgs.msg import CameraInfo, Image, JointState

    w, h = params['camera']['width'], params['camera']['height']
    fps, hz = params['camera']['rate'], params['motor']['rate']  # the camera's, the motor's
    image = Image(width=w, height=h, encoding='mono8', step=w, data=bytes(w * h))
    joints = JointState(name=['prism1', 'prism2'], position=[0.0] * 2, velocity=[0.0] * 2)
    info = CameraInfo(width=w, height=h, distortion_model='plumb_bob', d=[0.0] * 5)
    print(f'camera {w} x {h} mono8 at camera.rate {fps:g} Hz, '
          f'joint states at motor.rate {hz:g} Hz')
    for topic, msg, rate in (
        ('/camera/image_raw', image, fps),
        ('/camera/camera_info', info, fps),
        ('/prisms/joint_states', joints, hz),
        ('/prisms/command', PrismCommand(), fps),
        ('/tracker/observation', TrackerObservation(), fps),
    ):
        n = len(serialize_message(msg))
        print(f'  {topic}: {n} B x {rate:g} Hz = {n * rate / 1e6:.3f} MB/s '
              f'= {n * rate * 8 / 1e6:.2f} Mbit/s')


def clock_offset(config: Path, params: dict, offset: float = 1e-3) -> None:
    """Print the pixel error of a prism angle error of `offset` s at the top stage speed."""
    from risley_core.config import load_system
    from risley_core.optics import project, Solver

    system = load_system(config)
    solver = Solver(system.prisms)
    cx, cy = system.camera.principal_point
    speed = params['motor']['max_velocity_deg']
    d = math.radians(speed * offset)
    print(f'clock offset {offset * 1e3:g} ms at {speed:g} deg/s: {math.degrees(d):.3f} deg '
          'of prism angle; pixel error of a target centred before:')
    for r in (0.03, 0.12, 0.18):
        target = (r, 0.0, system.target_plane_z)
        a = solver.solve(target)
        errors = []
        for d1, d2 in ((d, d), (d, -d), (d, 0.0)):
            u, v = project(system, target, a.theta1 + d1, a.theta2 + d2)
            errors.append(math.hypot(u - cx, v - cy))
        print(f'  target {r * 1e3:.0f} mm off axis at D2: both prisms {errors[0]:.2f} px, '
              f'opposite {errors[1]:.2f} px, one prism {errors[2]:.2f} px')


def main() -> None:
    """Print both tables for the parameter file given."""
    from risley_core.config import load_parameters

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--config', type=Path, default=ROOT / 'config' / 'risley.yaml')
    args = parser.parse_args()
    # Each value as the node that uses it reads it: the camera's rate, the motor node's.
    params: dict = {}
    for node in ('camera', 'motor'):
        for key, value in load_parameters(args.config, node).items():
            group, _, name = key.partition('.')
            params.setdefault(group, {})[name] = value
    bandwidth(params)
    clock_offset(args.config, params)


if __name__ == '__main__':
    main()
