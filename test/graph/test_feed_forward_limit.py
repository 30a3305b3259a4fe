"""
A target that asks for more than the prisms' speed: the tracker clips the feed-forward and warns.

The target moves along a straight line that passes 15 mm from the pair's axis at 100 mm/s.
There the pair must turn fast (the line's azimuth about the axis turns at about v / d): up to
394 deg/s, against `motor.max_velocity_deg` = 150.  The run is real, in process
(`simulation.loop.simulate`) and through the node graph (sim and tracker nodes as separate
processes).  What the tracker says the target needs is checked against an estimate from the
path alone: the prism angles that point the boresight at the true target, found by
least squares on the forward trace (`optics.trace.trace`, checked against independent ray
tracers in test_prism_tilt.py / test_trace.py) continued along the path, finite-differenced
over the tracker's horizon.  Neither the tracker's solver nor its estimator is used for it.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from risley_core.control import TargetPath, Tracker, TrackerSettings
from risley_core.optics import trace
from risley_core.simulation import LoopSettings, simulate
from risley_msgs.msg import PrismCommand
from risley_ros.topics import stamp_nanoseconds
from risley_tools.experiment import Listener
from risley_tools.launcher import Graph
from suite import CONFIG, record_figure
import yaml

# 100 mm/s along y = 15 mm, from x = -60 to +60 mm, with 0.5 m/s^2 at both ends: the pass
# near the axis needs up to 394 deg/s (the estimate below), 2.6x the motors' 150 deg/s.
LINE = ((-0.06, 0.015), (0.06, 0.015))
SPEED = 0.1  # [m/s]
ACCELERATION = 0.5  # [m/s^2]
MAX_VELOCITY = math.radians(150.0)  # motor.max_velocity_deg of config/risley.yaml
# The tracker's figure against the estimate from the path, relative.  In process, over the
# frames that need more than the motors give, measured within 1.9 % (the Kalman filter's
# velocity error at constant speed: the speed's share of the figure is v / d, so its
# relative error is the velocity's); bound 5 %, 2.6x that.
REQUIRED_TOLERANCE = 0.05


def line_path():
    return TargetPath('waypoints', LINE, speed=SPEED, acceleration=ACCELERATION, loop=False)


def pointing_angles(system, x, y, guess):
    """Return the prism angles [rad] near `guess` pointing the boresight at (x, y) on the plane."""
    from scipy.optimize import least_squares

    def miss(a):
        p = trace(system.prisms, a[0], a[1], system.target_distance).target_point
        return [p[0] - x, p[1] - y]

    fit = least_squares(miss, guess, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert math.hypot(*fit.fun) < 1e-9, f'no exact pointing at ({x}, {y})'
    return fit.x


class PathAngles:
    """
    The angles of `pointing_angles` along `path`, over time.

    Continued in 2 ms steps from `start`, so that they stay on one solution branch (the least
    motion, as the tracker chooses).
    """

    def __init__(self, system, path, start, step=0.002):
        self.system, self.path = system, path
        self.grid = np.arange(0.0, path.duration + 0.3, step)
        angles, a = [], np.asarray(start, float)
        for t in self.grid:
            a = self.solve(t, a)
            angles.append(a)
        self.angles = np.array(angles)

    def solve(self, t, guess):
        x, y, _ = self.path.at(t)
        return pointing_angles(self.system, x, y, guess)

    def at(self, t):
        """Return the angles at t, solved from the grid's nearest earlier sample."""
        i = min(max(int(np.searchsorted(self.grid, t)) - 1, 0), len(self.grid) - 1)
        return self.solve(t, self.angles[i])

    def chord_speed(self, t, h):
        """Return (omega1, omega2) [rad/s] that reach the angles at t + h from those at t."""
        return (self.at(t + h) - self.at(t)) / h

    def peak_chord_speed(self, h):
        """Return the largest max(|omega1|, |omega2|) of `chord_speed` on the path [rad/s]."""
        k = max(int(round(h / (self.grid[1] - self.grid[0]))), 1)
        span = self.grid[k] - self.grid[0]
        return float(np.max(np.abs(self.angles[k:] - self.angles[:-k])) / span)


def start_angles(system, path):
    """Return angles on the path's start point: the best of a 5 deg grid, then least squares."""
    x, y, _ = path.at(0.0)
    grid = np.radians(np.arange(-180.0, 180.0, 5.0))

    def miss(a):
        p = trace(system.prisms, a[0], a[1], system.target_distance).target_point
        return math.hypot(p[0] - x, p[1] - y)

    best = min(((a1, a2) for a1 in grid for a2 in grid), key=miss)
    return tuple(float(a) for a in pointing_angles(system, x, y, best))


@pytest.fixture(scope='module')
def truth(system):
    path = line_path()
    start = start_angles(system, path)
    return path, start, PathAngles(system, path, start)


def test_the_line_needs_more_than_the_motors_give(truth):
    """Check the path itself: its pass near the axis needs well over 150 deg/s."""
    path, _, angles = truth
    peak = angles.peak_chord_speed(1.0 / 30.0)
    assert 2.0 * MAX_VELOCITY < peak < 4.0 * MAX_VELOCITY, math.degrees(peak)


class RecordingTracker(Tracker):
    """The tracker as it is, keeping each frame's command and observation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.frames = []

    def step(self, stamp, detection, angles, now=None):
        command, obs = super().step(stamp, detection, angles, now)
        self.frames.append((stamp, command, obs))
        return command, obs


def test_in_process_the_tracker_reports_what_the_path_needs_and_clips_the_feed_forward(
    system, truth
):
    """
    Check the in-process loop on the line: required speed, feed-forward, status text.

    Each frame's `required_velocity` is the speed that takes the prisms from the pointing
    at the target predicted for when the command takes effect to the one a frame later;
    the estimate is the same chord on the true path (effect time = exposure + the loop's
    20 ms latency, horizon = the frame period).  Every command's feed-forward is within
    the limit, at the limit where the target needs more, and points the way the path goes.
    """
    path, start, angles = truth
    loop = LoopSettings(duration=path.duration + 0.3, start_angles=start)
    tracker = RecordingTracker(system, settings=TrackerSettings())
    records = simulate(system, system, path, loop, TrackerSettings(), tracker=tracker)
    assert all(r.detected is not None for r in records), 'the marker was lost'
    effect_delay = loop.latency - loop.transport_latency + tracker.settings.command_latency
    h = 1.0 / loop.camera_rate
    needing, ratios, expected_peak = 0, [], 0.0
    for stamp, command, obs in tracker.frames:
        assert command is not None and obs.status == 'ok', (stamp, obs.status_text)
        fastest = max(abs(command.omega1), abs(command.omega2))
        assert fastest <= MAX_VELOCITY * (1 + 1e-12), (
            f'feed-forward {math.degrees(fastest):.0f} deg/s above the limit at {stamp:.3f} s')
        w = angles.chord_speed(stamp + effect_delay, h)
        need = float(np.max(np.abs(w)))
        expected_peak = max(expected_peak, need)
        if need <= MAX_VELOCITY * (1 + REQUIRED_TOLERANCE):
            continue
        needing += 1
        ratios.append(obs.required_velocity / need)
        # Clipped, not dropped: at the limit, each stage turning the way the path goes.
        assert fastest == pytest.approx(MAX_VELOCITY, rel=1e-9), (stamp, math.degrees(fastest))
        assert np.sign(command.omega1) == np.sign(w[0]) and np.sign(command.omega2) == np.sign(
            w[1]), (stamp, command, np.degrees(w))
        assert 'target needs' in obs.status_text and 'motors give 150 deg/s' in obs.status_text
    assert needing >= 10, f'{needing} frames needed more than the motors give'
    worst = max(abs(r - 1.0) for r in ratios)
    record_figure('feed_forward_limit_in_process', frames_over_the_limit=needing,
                  required_over_path_min=min(ratios), required_over_path_max=max(ratios))
    assert worst < REQUIRED_TOLERANCE, (
        f'required_velocity / estimate from the path: {min(ratios):.3f}..{max(ratios):.3f}'
    )
    # "Needs up to": the largest figure, against the path's largest at the same frames.
    peak = max(obs.required_velocity for _, _, obs in tracker.frames)
    assert peak == pytest.approx(expected_peak, rel=REQUIRED_TOLERANCE)


class Probe(Listener):
    """The experiment's listener, also keeping /prisms/command and the tracker's /diagnostics."""

    def __init__(self):
        super().__init__(None)
        self.commands, self.diagnostics = [], []
        self.node.create_subscription(PrismCommand, '/prisms/command', self.commands.append, 200)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 50)

    def _diag(self, m):
        for s in m.status:
            if s.hardware_id == 'risley tracker':
                values = {kv.key: kv.value for kv in s.values}
                self.diagnostics.append((stamp_nanoseconds(m.header.stamp), s.level, s.message,
                                         values))


COMMAND_LATENCY = 0.005  # [s] tracker.command_latency of config/risley.yaml
# The graph runs on the sim's clock at half speed (sim.publish_clock, use_sim_time): on a
# machine loaded by other processes the tracker's frames came 100-200 ms late at full speed,
# and a frame located with angles extrapolated across such a gap, 0.5 mm off while the
# prisms turned at 150 deg/s, made the estimator ask for 460-700 deg/s (in 4 of 12 runs).
# Simulated time waits for the sim; what the tracker computes per frame is the same.
TIME_SCALE = 0.5
START_DELAY = 3.0  # [s] simulated, before the target moves: DDS discovery settles (6 s wall)
AFTER = 2.5  # [s] simulated after the path: a 1 Hz report of the 2 s after the pass


@pytest.mark.graph
def test_through_the_graph_the_tracker_warns_what_the_path_needs_and_clips_the_commands(
    tmp_path, system, truth
):
    """
    Check the sim + tracker graph on the line: /diagnostics, /prisms/command.

    While the target rests at the start, the tracker reports OK.  After the pass it warns
    "the target needs up to N deg/s", N (`needed_velocity_deg`, the largest figure of the
    last 2 s) within the tolerance of the path's figure at the frames it processed; every
    command's feed-forward is within 150 deg/s and some are at it.
    """
    path, start, angles = truth
    overlay = {
        'target': {'mode': 'waypoints', 'waypoints': [c for p in LINE for c in p],
                   'speed': SPEED, 'acceleration': ACCELERATION, 'loop': False},
        'sim': {'start_delay': START_DELAY, 'publish_clock': True, 'time_scale': TIME_SCALE},
        'motor': {'initial_angles_deg': [math.degrees(a) for a in start]},
    }
    f = tmp_path / 'line.yaml'
    f.write_text(yaml.safe_dump({'/**': {'ros__parameters': overlay}}))
    probe = Probe()
    graph = Graph('sim', [str(CONFIG), str(f)], parameters=['use_sim_time:=true'], echo=False,
                  log_dir=str(tmp_path / 'logs'))
    try:
        deadline = time.monotonic() + 30.0
        while probe.first_target_stamp is None and time.monotonic() < deadline:
            assert not graph.failed(), ''.join(graph.failed()[0].lines)
            time.sleep(0.05)
        assert probe.first_target_stamp is not None, 'no /sim/target within 30 s'
        end = probe.first_target_stamp + START_DELAY + path.duration + AFTER
        deadline = time.monotonic() + (START_DELAY + path.duration + AFTER) / TIME_SCALE + 20.0
        while probe.newest_target_stamp < end and time.monotonic() < deadline:
            assert not graph.failed(), ''.join(graph.failed()[0].lines)
            time.sleep(0.1)
    finally:
        graph.stop()
        probe.close()
    assert probe.newest_target_stamp >= end, 'the run ended before the path did'
    # When the path began: the first frame off its start, less the time the path takes to go
    # that far (bisection on its clock).
    moving = [k for k, (x, y, _) in sorted(probe.targets.items())
              if math.hypot(x - LINE[0][0], y - LINE[0][1]) > 1e-9]
    assert moving, 'the target never moved'
    x, y, _ = probe.targets[moving[0]]
    gone, lo, hi = math.hypot(x - LINE[0][0], y - LINE[0][1]), 0.0, path.duration
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        px, py, _ = path.at(mid)
        lo, hi = (mid, hi) if math.hypot(px - LINE[0][0], py - LINE[0][1]) < gone else (lo, mid)
    t0 = moving[0] * 1e-9 - lo
    assert all(o.detected for o in probe.observations
               if stamp_nanoseconds(o.header.stamp) * 1e-9 >= t0), 'the marker was lost'
    # Every command within the limit; the pass's at it (clipped, not zeroed).
    speeds = [max(abs(c.prism1_velocity), abs(c.prism2_velocity)) for c in probe.commands]
    passing = [s for c, s in zip(probe.commands, speeds)
               if t0 <= stamp_nanoseconds(c.header.stamp) * 1e-9 <= t0 + path.duration]
    assert len(passing) > 0.5 * 30 * path.duration, f'{len(passing)} commands during the pass'
    assert max(speeds) <= MAX_VELOCITY * (1 + 1e-12), (
        f'a command with {math.degrees(max(speeds)):.0f} deg/s of feed-forward')
    at_limit = sum(1 for s in passing if s == pytest.approx(MAX_VELOCITY, rel=1e-9))
    assert at_limit >= 1, 'no command at the limit'
    # OK while the target rests at its start (after the first frames); then the warning,
    # from the run itself.
    first_frame = min(stamp_nanoseconds(o.header.stamp) for o in probe.observations) * 1e-9
    resting = [(lv, m) for ns, lv, m, _ in probe.diagnostics if first_frame + 1.0 < ns * 1e-9 < t0]
    assert resting and all(lv == DiagnosticStatus.OK for lv, _ in resting), resting
    after = [(lv, m, math.radians(float(v['needed_velocity_deg'])))
             for ns, lv, m, v in probe.diagnostics if ns * 1e-9 > t0]
    warned = [m for lv, m, _ in after
              if lv == DiagnosticStatus.WARN and 'the target needs up to' in m]
    assert warned, ('no "the target needs up to" warning; reported after the start: '
                    f'{[(lv, m) for lv, m, _ in after]}')
    # Each report of a figure above the limit warns (and the tracker warns of nothing else
    # first: its status stays "ok" on this path).
    assert all(lv == DiagnosticStatus.WARN for lv, _, w in after if w > MAX_VELOCITY), after
    needed = max(w for _, _, w in after)
    # The path's figure at the frames the tracker processed (30 Hz frames fall up to 17 ms
    # from the peak, 1.2 % below it, and a busy machine drops some): the chord from each
    # command's effect time, its publication (exposure + `latency`) plus
    # tracker.command_latency, over a frame.
    expected = max(
        float(np.max(np.abs(angles.chord_speed(
            stamp_nanoseconds(o.header.stamp) * 1e-9 - t0 + o.latency + COMMAND_LATENCY,
            1.0 / 30.0))))
        for o in probe.observations
    )
    record_figure('feed_forward_limit_graph', needed_deg_s=math.degrees(needed),
                  path_at_processed_frames_deg_s=math.degrees(expected),
                  path_peak_deg_s=math.degrees(angles.peak_chord_speed(1.0 / 30.0)),
                  commands_at_the_limit=at_limit, commands_in_the_pass=len(passing))
    assert needed == pytest.approx(expected, rel=REQUIRED_TOLERANCE), (
        f'needed {math.degrees(needed):.0f} deg/s, the path {math.degrees(expected):.0f} deg/s'
    )
    assert any(f'needs up to {math.degrees(needed):.0f} deg/s' in m for m in warned), warned
