"""
`risley calibrate`: calibrate the bench from images of a marker at known positions.

The procedure and the model are `risley_core.calibration` (ROS-free); this module
gets the observations and writes the calibrated parameter file:

* ``--sim``: starts the sim node alone (no tracker) with an error set injected
  (`--errors`, default `REALISTIC_ERRORS`)
  by a parameter overlay, one run per known target position (the sim's static
  target), drives the prisms through the planned orientations by publishing
  /prisms/command, waits for the stages to settle, detects the marker in
  /camera/image_raw (`risley_core.imaging.detect`) and reads the encoder angles of that frame
  from /prisms/joint_states.  ``--inprocess`` does the same without ROS (render and
  detect in this process, `calibration.observe_rendered`).
* ``--bag PATH``: offline, from a rosbag2 bag with /tracker/observation (pixel,
  detected, prism angles at exposure).  Frames whose angles equal those of the frame
  before (prisms at rest) are used; the known target of a frame is given by
  ``--target X Y`` (the nearest one to where the nominal model locates it) or, for a
  simulator bag, by /sim/target (``--sim-targets``).  The tracker that recorded the bag
  applied ``--applied-offset-deg`` (default: none) to its angles; it is taken off.

``--camera-file FILE``: the intrinsics and lens distortion of an existing camera calibration
(ROS camera_calibration ost.yaml or OpenCV FileStorage YAML, `calibration.camera_file`) are the
nominal camera's: f (f_x times the configured pixel size), c_x, c_y and D are held in the fit
and written to the output file as the file gave them; with the principal point known, the
camera's tilt and offset separate from it and the whole pose is freed (``--free-pose``
overrides: none, roll, rotation, all).  With ``--sim`` the simulated bench then has the file's
intrinsics (errors.focal_length and errors.principal_point are not injected).

Then `calibration.fit`, the report (estimates, standard errors, correlations,
identifiability, which parameters stay unidentifiable and why) and the YAML (``--output``,
default output/calibration/calibrated.yaml) to load after config/risley.yaml with a second
--params-file.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys
import threading
import time

import numpy as np
from risley_core import calibration as cal
from risley_core.apps.arguments import error_set_argument, ERRORS_HELP
from risley_core.config import (
    default_config_path,
    load_parameters,
    system_from_parameters,
    write_parameters,
)
from risley_core.control import encoder_offsets_from_parameters
from risley_core.optics import locate_batch, perturbed_from_parameters, System
from risley_core.studies import error_set
from risley_tools.background import BackgroundNode

DEFAULT_TARGETS = cal.SIM_TARGETS  # [m] on the plane at D2
FREE_POSE = {
    'none': (),
    'roll': ('pose_rotation_z',),
    'rotation': ('pose_rotation_x', 'pose_rotation_y', 'pose_rotation_z'),
    'all': cal.POSE_PARAMETERS,
}


def assign_targets(nominal: System, u, v, theta1, theta2, targets) -> np.ndarray:
    """Return the index of the known target nearest where the nominal model locates each pixel."""
    hits = locate_batch(
        nominal,
        np.asarray(u, float),
        np.asarray(v, float),
        np.asarray(theta1, float),
        np.asarray(theta2, float),
    ).target_point
    t = np.asarray(targets, float)
    d = np.hypot(hits[:, None, 0] - t[None, :, 0], hits[:, None, 1] - t[None, :, 1])
    return np.argmin(d, axis=1)


def observations_from_bag(
    path,
    nominal: System,
    targets=None,
    applied_offsets=(0.0, 0.0),
    sim_targets: bool = False,
    rest_tolerance: float = 1e-7,
):
    """
    Read (observations, targets) from a bag.

    From its /tracker/observation (and /sim/target with `sim_targets`).  Only detected frames
    taken at rest (angles within `rest_tolerance` rad of the previous frame's) count.
    """
    from risley_ros.topics import stamp_nanoseconds
    from risley_tools.recorder import read_bag

    topics = ['/tracker/observation'] + (['/sim/target'] if sim_targets else [])
    rows, truth = [], {}
    for topic, _, msg in read_bag(path, topics):
        stamp = stamp_nanoseconds(msg.header.stamp)
        if topic == '/sim/target':
            truth[stamp] = (float(msg.point.x), float(msg.point.y))
        else:
            rows.append(
                (
                    stamp,
                    bool(msg.detected),
                    float(msg.u),
                    float(msg.v),
                    float(msg.prism1_angle) - applied_offsets[0],
                    float(msg.prism2_angle) - applied_offsets[1],
                )
            )
    rows.sort()
    kept = []
    for prev, row in zip(rows, rows[1:]):
        at_rest = (
            abs(row[4] - prev[4]) <= rest_tolerance and abs(row[5] - prev[5]) <= rest_tolerance
        )
        if row[1] and at_rest and all(map(math.isfinite, row[2:])):
            kept.append(row)
    if sim_targets:
        positions = sorted({truth[r[0]] for r in kept if r[0] in truth})
        index = {p: i for i, p in enumerate(positions)}
        obs = [
            cal.Sighting(r[4], r[5], r[2], r[3], index[truth[r[0]]])
            for r in kept
            if r[0] in truth
        ]
        return obs, positions
    if not targets:
        raise ValueError('give the known target positions (--target X Y) or --sim-targets')
    if not kept:
        return [], list(targets)
    k = np.array(kept)
    which = assign_targets(nominal, k[:, 2], k[:, 3], k[:, 4], k[:, 5], targets)
    return [cal.Sighting(r[4], r[5], r[2], r[3], int(i)) for r, i in zip(kept, which)], list(
        targets
    )


# --- the ROS simulation -------------------------------------------------------------------
class _Driver(BackgroundNode):
    """Publishes prism commands, listens to joint states and camera frames."""

    def __init__(self):
        from rclpy.qos import QoSProfile
        from risley_msgs.msg import PrismCommand
        from risley_ros.topics import COMMAND_PUB_QOS, JOINT_STATE_SUB_QOS
        from sensor_msgs.msg import Image, JointState

        super().__init__('risley_calibrate')
        self.lock = threading.Lock()
        self.joints: list[tuple[float, float, float, float, float]] = []  # t, th1, th2, w1, w2
        self.frame = None  # (stamp [s], msg)
        self._cmd_type = PrismCommand
        self.pub = self.node.create_publisher(PrismCommand, '/prisms/command', COMMAND_PUB_QOS)
        self.node.create_subscription(
            JointState, '/prisms/joint_states', self._joint, JOINT_STATE_SUB_QOS
        )
        self.node.create_subscription(Image, '/camera/image_raw', self._image, QoSProfile(depth=2))
        self.start()

    def _joint(self, m):
        from risley_ros.topics import read_joint_state, stamp_seconds

        try:
            stamp, values = stamp_seconds(m.header.stamp), read_joint_state(m)
        except ValueError:
            return  # the sim publishes none such; skipped without a word
        with self.lock:
            self.joints.append((stamp, *values))
            del self.joints[:-400]

    def _image(self, m):
        from risley_ros.topics import stamp_seconds

        try:
            stamp = stamp_seconds(m.header.stamp)
        except ValueError:
            return
        with self.lock:
            self.frame = (stamp, m)

    def command(self, theta1: float, theta2: float) -> None:
        msg = self._cmd_type()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = 'prism'
        msg.prism1_angle, msg.prism2_angle = float(theta1), float(theta2)
        msg.prism1_velocity = msg.prism2_velocity = 0.0
        self.pub.publish(msg)

    def settled_frame(self, theta1, theta2, timeout: float, tolerance: float = 3e-4):
        """
        Wait for the stages to rest at the command, then for a frame exposed after that.

        Return (frame msg, encoder angles at its stamp) or None.
        """
        deadline = time.monotonic() + timeout
        rest_since = None
        last_cmd = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() - last_cmd > 0.1:  # re-send: commands are taken best effort
                self.command(theta1, theta2)
                last_cmd = time.monotonic()
            with self.lock:
                j = self.joints[-1] if self.joints else None
                frame = self.frame
            # At the command up to whole turns: the stages go the shorter way (the sim and
            # the motor node unwrap a command against the readings).
            if (
                j is not None
                and abs(math.remainder(j[1] - theta1, 2.0 * math.pi)) < tolerance
                and abs(math.remainder(j[2] - theta2, 2.0 * math.pi)) < tolerance
                and abs(j[3]) < 1e-3
                and abs(j[4]) < 1e-3
            ):
                if rest_since is None:
                    rest_since = j[0] + 0.15  # and a little more for the servo to stop
                elif frame is not None and frame[0] > rest_since:
                    with self.lock:
                        near = min(self.joints, key=lambda s: abs(s[0] - frame[0]))
                    if abs(near[0] - frame[0]) < 0.02:
                        return frame[1], (near[1], near[2])
            else:
                rest_since = None
            time.sleep(0.01)
        return None


def observe_ros(
    config: Path,
    out: Path,
    nominal: System,
    targets,
    plan,
    errors: dict,
    echo: bool = False,
    timeout: float = 10.0,
) -> list[cal.Sighting]:
    """
    Run the sim node (no tracker) once per target and observe the plan.

    Its output goes to a log per target under `out` and, with `echo` (`--verbose`), to stdout.
    """
    from risley_core.imaging import MarkerDetector
    from risley_ros.images import to_gray
    from risley_tools.launcher import Graph

    detector = MarkerDetector()
    observations: list[cal.Sighting] = []
    for index, xy in enumerate(targets):
        steps = [q for q in plan if q.target == index]
        if not steps:
            continue
        overlay = out / f'sim_target{index}.yaml'
        write_parameters(
            overlay,
            {
                **errors,
                'target.mode': 'static',
                'target.waypoints': [float(xy[0]), float(xy[1])],
                'target.loop': True,
                'target.dwell': 1000.0,
                'motor.initial_angles_deg': [
                    math.degrees(steps[0].theta1),
                    math.degrees(steps[0].theta2),
                ],
            },
        )
        driver = _Driver()
        graph = Graph(
            'sim-alone',
            [str(config), str(overlay)],
            echo=echo,
            log_dir=str(out / f'sim_target{index}'),
        )
        try:
            start = time.monotonic()
            while not driver.joints and time.monotonic() - start < 20.0:
                if graph.failed():
                    raise RuntimeError(f'the sim node exited; see {out / f"sim_target{index}"}')
                time.sleep(0.05)
            if not driver.joints:
                raise RuntimeError('no joint states from the sim node within 20 s')
            for i, q in enumerate(steps):
                got = driver.settled_frame(q.theta1, q.theta2, timeout)
                if got is None:
                    print(
                        f'  target {index} orientation {i}: stages did not settle', file=sys.stderr
                    )
                    continue
                msg, enc = got
                found = detector.detect(to_gray(msg), near=q.pixel)
                if found is None:
                    print(f'  target {index} orientation {i}: no marker', file=sys.stderr)
                    continue
                observations.append(cal.Sighting(enc[0], enc[1], found.u, found.v, index))
            print(
                f'  target {index} at ({xy[0] * 1e3:.0f}, {xy[1] * 1e3:.0f}) mm: '
                f'{sum(o.target == index for o in observations)}/{len(steps)} observations',
                flush=True,
            )
        finally:
            graph.stop()
            driver.close()
    return observations


def main(args) -> int:
    from dataclasses import replace

    from risley_core.calibration.camera_file import CameraFileError, load_camera_file

    config = Path(args.config) if args.config else default_config_path()
    params = load_parameters(config)
    nominal = system_from_parameters(params)
    fixed: tuple[str, ...] = ()
    free_pose = cal.DEFAULT_FREE_POSE
    camera_params: dict = {}
    if args.camera_file:
        try:
            intrinsics = load_camera_file(args.camera_file)
            nominal = replace(nominal, camera=intrinsics.camera(nominal.camera))
            camera_params = intrinsics.parameters(nominal.camera)
        except CameraFileError as exc:
            print(f'risley calibrate: --camera-file: {exc}', file=sys.stderr)
            return 2
        cam = nominal.camera
        print(
            f'camera file {args.camera_file} ({intrinsics.file_format}): f_x {intrinsics.fx:.6g}, '
            f'f_y {intrinsics.fy:.6g} px (square pixels: their mean, {cam.fx:.6g} px, the '
            f'aspect {intrinsics.aspect_error:+.2e} left out; f = {cam.focal_length * 1e3:.6g} mm '
            f'at the configured pixel size {cam.pixel_size * 1e6:g} um), principal point '
            f'({cam.principal_point[0]:.6g}, {cam.principal_point[1]:.6g}) px, '
            f'{cam.distortion_model} {list(cam.distortion)}: held in the fit'
        )
        fixed = cal.INTRINSICS
        free_pose = cal.CAMERA_FILE_FREE_POSE
    if args.free_pose is not None:
        free_pose = FREE_POSE[args.free_pose]
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    truth = None
    if args.bag:
        offsets = [math.radians(a) for a in args.applied_offset_deg]
        targets = [tuple(t) for t in args.target] if args.target else None
        observations, targets = observations_from_bag(
            args.bag, nominal, targets, offsets, args.sim_targets
        )
        print(f'{len(observations)} observations at rest from {args.bag}')
    else:
        targets = [tuple(t) for t in args.target] if args.target else list(DEFAULT_TARGETS)
        errors = {} if args.no_errors else error_set(args.errors)
        if args.camera_file:  # the bench's intrinsics are the file's
            errors.pop('errors.focal_length', None)
            errors.pop('errors.principal_point', None)
            errors.update(camera_params)
        true = perturbed_from_parameters(nominal, errors)
        true_offsets = encoder_offsets_from_parameters(errors)
        truth = cal.parameter_vector(true, true_offsets)
        plan = cal.orientations(nominal, targets, args.orientations)
        print(
            f'plan: {len(plan)} orientations for {len(targets)} targets; errors injected: '
            f'{"none" if not errors else args.errors}',
            flush=True,
        )
        if args.inprocess:
            observations = cal.observe_rendered(
                true, true_offsets, targets, plan, errors.get('errors.detection_noise', 0.0)
            )
        else:
            observations = observe_ros(
                config, out.parent, nominal, targets, plan, errors, args.verbose
            )
    if len(observations) < 6:
        print(
            f'risley calibrate: only {len(observations)} observations; nothing fitted',
            file=sys.stderr,
        )
        return 1
    result = cal.fit(observations, targets, nominal, fixed=fixed, free_pose=free_pose)
    print(cal.report(result, truth))
    cal.write_parameter_file(result, out)
    print(f'calibrated parameters: {out} (load after {config} with a second --params-file)')
    return 0


HELP = 'calibrate the bench from a marker at known positions'
DESCRIPTION = __doc__
RAW_DESCRIPTION = True  # its list of modes


def add_arguments(p) -> None:
    """Add the flags of `risley calibrate` to the parser `p`."""
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument(
        '--sim', action='store_true', help='observe in the simulator with an error set injected'
    )
    mode.add_argument('--bag', metavar='PATH', help='observations from a recorded bag')
    p.add_argument(
        '--inprocess', action='store_true', help='with --sim: render and detect in this process'
    )
    p.add_argument('--no-errors', action='store_true', help='with --sim: a perfect bench')
    p.add_argument('--errors', type=error_set_argument, default='realistic', metavar='SET',
                   help='with --sim: the errors injected: ' + ERRORS_HELP)
    p.add_argument('--config', default=None, help='parameter file (default config/risley.yaml)')
    p.add_argument(
        '--target',
        nargs=2,
        type=float,
        action='append',
        metavar=('X', 'Y'),
        help='known target position on the plane at D2 [m]; repeat',
    )
    p.add_argument(
        '--sim-targets', action='store_true', help='with --bag: targets from /sim/target'
    )
    p.add_argument(
        '--applied-offset-deg',
        nargs=2,
        type=float,
        default=[0.0, 0.0],
        metavar=('O1', 'O2'),
        help='with --bag: encoder offsets the recording tracker applied [deg]',
    )
    p.add_argument(
        '--orientations', type=int, default=13, help='orientations per solution set and target'
    )
    p.add_argument(
        '--camera-file',
        metavar='FILE',
        help='intrinsics and distortion from a ROS (ost.yaml) or OpenCV camera calibration file',
    )
    p.add_argument(
        '--free-pose',
        choices=tuple(FREE_POSE),
        default=None,
        help='camera pose elements to fit (default: roll; all with --camera-file)',
    )
    p.add_argument('--output', default='output/calibration/calibrated.yaml', help='YAML to write')
    p.add_argument('--verbose', action='store_true', help="show the sim node's output")
