"""
The sim's settable parameters: a new value set while it runs, and what changes.

One function per parameter (or kind of parameter), each on a `live_rigs.SimRig`: the sim
renders the same frame frame after frame while nothing changes (no sensor noise, a static
target, the stages at rest), so the frames before the set are the control; afterwards the
frames, /sim/target, the joint states or the true prism angles must show the new value,
by a property derived here from the value (a marker moved by the principal point's shift,
a circle of the new radius, a reading shifted by A sin(motor + phase), a speed at the new
limit) or, for the geometry errors whose image is not worked out here, a marker that moved.

Test code only; `EFFECTS` is read by test_live_parameters.py.
"""

import math
import statistics

from live_rigs import (
    centroid,
    MARKER_PIXEL,
    marker_point,
    SIM_ANGLES_DEG,
    SIM_CAMERA,
    SimRig,
    stamp_of,
)
import numpy as np
from rclpy.parameter import Parameter
from risley_ros.images import image_to_numpy

PERIOD = 0.01  # [s] between frames (sim.camera_rate 100 Hz)
COUNT = 2 * math.pi / 65536  # [rad] one encoder count (motor.encoder_counts)
PP = SIM_CAMERA['camera.principal_point']
F_OVER_P = 0.016 / SIM_CAMERA['camera.pixel_size']  # [px] focal length in pixels


def set_value(rig, effect) -> float:
    """Set the effect's value on the sim; return the sim's clock just after."""
    result = rig.sim.set_parameters([Parameter(effect.name, value=effect.value)])[0]
    assert result.successful, f'{effect.name} = {effect.value!r} refused: {result.reason}'
    return rig.now()


def marker_track(rig, effect, n=3):
    """(centroids of n frames before, of n frames after the set) [px]; the ones before alike."""
    before = [centroid(image_to_numpy(m)) for m in rig.wait(rig.frames, n)]
    assert all(c == before[0] for c in before), f'frames differ before any set: {before}'
    assert math.dist(before[0], MARKER_PIXEL) < 0.5, before[0]
    t = set_value(rig, effect)
    after = [centroid(image_to_numpy(m)) for m in rig.wait(rig.frames, n, after=t + PERIOD)]
    return before, after


# -- the bench's geometry -------------------------------------------------------------------
def moves_marker(effect, graph):
    """Check that a new geometry error moves the marker's image (still to the bit before)."""
    before, after = marker_track(SimRig(graph, effect.base), effect)
    shift = math.dist(before[0], after[0])
    # Smallest measured: errors.axis_tilt_deg 0.15 px, the others 0.6 - 2.2 px.
    assert shift > 0.05, shift
    return {'shift_px': shift}


def principal_point(effect, graph):
    """Check that the image moves by the principal point's error, (4, -3) px."""
    before, after = marker_track(SimRig(graph, effect.base), effect)
    du, dv = after[0][0] - before[0][0], after[0][1] - before[0][1]
    # measured (4.0000, -2.9991) px
    assert abs(du - effect.value[0]) < 0.02 and abs(dv - effect.value[1]) < 0.02, (du, dv)
    return {'shift_px': (du, dv)}


def roll(effect, graph):
    """Check that a roll of the camera turns the image about the principal point."""
    before, after = marker_track(SimRig(graph, effect.base), effect)

    def polar(c):
        return math.hypot(c[0] - PP[0], c[1] - PP[1]), math.atan2(c[1] - PP[1], c[0] - PP[0])

    (r0, a0), (r1, a1) = polar(before[0]), polar(after[0])
    turned = abs(math.degrees(a1 - a0))
    # measured 2.95 deg, radius +0.04 px (the marker's blob is not round through the prisms)
    assert abs(turned - effect.value[2]) < 0.15 and abs(r1 - r0) < 0.1, (turned, r1 - r0)
    return {'turned_deg': turned}


def distortion(effect, graph):
    """k1: the marker moves outwards by k1 r^3 (p / f)^2, r its distance from the centre."""
    before, after = marker_track(SimRig(graph, effect.base), effect)
    r0 = math.hypot(before[0][0] - PP[0], before[0][1] - PP[1])
    radial = math.hypot(after[0][0] - PP[0], after[0][1] - PP[1]) - r0
    predicted = effect.value[0] * r0**3 / F_OVER_P**2
    # measured 1.363 px against 1.304 predicted (the blob grows too); bound 2x that
    assert abs(radial - predicted) < 0.1 * predicted, (radial, predicted)
    return {'radial_px': radial, 'predicted_px': predicted}


def target_distance(effect, graph):
    """Check that the true plane moves: /sim/target's z, and the marker's image."""
    rig = SimRig(graph, effect.base)
    z0 = rig.wait(rig.targets, 1)[0].point.z
    before, after = marker_track(rig, effect)
    z1 = rig.wait(rig.targets, 1, after=rig.now() + PERIOD)[0].point.z
    assert abs(z1 - z0 - effect.value) < 1e-12, (z0, z1)
    assert math.dist(before[0], after[0]) > 0.5
    return {'shift_px': math.dist(before[0], after[0])}


# -- encoders, gears, detection -------------------------------------------------------------
def readings(rig, effect):
    """Joint-state positions before and after the set (the stages stand: they do not move)."""
    before = rig.wait(rig.joints, 5)[-1].position
    t = set_value(rig, effect)
    after = rig.wait(rig.joints, 5, after=t + 0.006)[-1].position
    return before, after


def encoder_offset(effect, graph):
    """Check reading = motor - offset: the readings move by minus the offset."""
    before, after = readings(SimRig(graph, effect.base), effect)
    for i in range(2):
        shift = after[i] - before[i]
        assert abs(shift + math.radians(effect.value[i])) <= COUNT, (i, shift)
    return {}


def encoder_periodic(effect, graph):
    """Check reading = motor - offset + A sin(motor + phase): shifted as that term."""
    keys = ('errors.encoder_periodic_deg', 'errors.encoder_periodic_phase_deg')
    old = [effect.base.get(k, [0.0, 0.0]) for k in keys]
    new = [effect.value if k == effect.name else v for k, v in zip(keys, old)]
    before, after = readings(SimRig(graph, effect.base), effect)
    for i in range(2):
        motor = math.radians(SIM_ANGLES_DEG[i])

        def term(amplitude, phase, i=i, motor=motor):
            return math.radians(amplitude[i]) * math.sin(motor + math.radians(phase[i]))

        predicted = term(*new) - term(*old)
        shift = after[i] - before[i]
        assert abs(shift - predicted) <= COUNT, (i, shift, predicted)
    return {}


def backlash(effect, graph):
    """
    After a move in +, the prism lags its motor by half the play.

    The true prism angle (/sim/prism_angles) against the reading of the same instant (no
    encoder error: the motor angle, quantised), at rest after a move of 0.3 rad.  The motor
    overshoots a little as it stops (measured 1.3 mrad) and comes back inside the play, the
    prism staying: the lag is half the play less that.
    """
    rig = SimRig(graph, effect.base)
    start = rig.wait(rig.joints, 3)[-1].position
    set_value(rig, effect)
    rig.hold((start[0] + 0.3, start[1] + 0.3))
    rig.graph.spin_for(1.0)  # 0.3 rad at 150 deg/s, then the position loop settles
    prisms = rig.wait(rig.prisms, 3, after=rig.now() - 0.05)
    joints = {stamp_of(m): m.position for _, m in rig.joints}
    lags = [[p - r for p, r in zip(m.position, joints[stamp_of(m)])] for m in prisms]
    for lag in lags:
        for i in range(2):
            half = 0.5 * math.radians(effect.value[i])
            # bound: a fifth of the half play (>= 26 mrad) for the overshoot
            assert -half - COUNT <= lag[i] <= -0.8 * half, (i, lag[i], -half)
    return {'lag_rad': lags[-1]}


def detection_noise(effect, graph):
    """Check that the marker's image is shifted at random, by about the std, per axis."""
    rig = SimRig(graph, effect.base)
    before, after = rig.wait(rig.frames, 3), None
    c0 = [centroid(image_to_numpy(m)) for m in before]
    assert all(c == c0[0] for c in c0)
    t = set_value(rig, effect)
    after = [centroid(image_to_numpy(m)) for m in rig.wait(rig.frames, 40, after=t + PERIOD)]
    spread = [statistics.pstdev(c[i] for c in after) for i in range(2)]
    # 40 frames: a std estimated within some 11 %; bound -40 % / +50 %
    assert all(0.6 * effect.value < s < 1.5 * effect.value for s in spread), spread
    return {'std_px': spread}


def noise_sigma(effect, graph):
    """Sensor noise: two frames of the same scene differ by sqrt(2) sigma per pixel."""
    rig = SimRig(graph, effect.base)
    before = [image_to_numpy(m).astype(float) for m in rig.wait(rig.frames, 2)]
    assert np.array_equal(before[0], before[1])
    t = set_value(rig, effect)
    after = [image_to_numpy(m).astype(float) for m in rig.wait(rig.frames, 2, after=t + PERIOD)]
    sigma = float(np.std(after[1] - after[0]) / math.sqrt(2.0))
    # 13872 pixels: the std within 1 %; clipping at 0 and 255 lowers it a little; bound 10 %
    assert abs(sigma - effect.value) < 0.1 * effect.value, sigma
    return {'sigma_dn': sigma}


# -- the exposure ---------------------------------------------------------------------------
def stamp_offsets(rig, effect, offsets):
    """
    Return, for frames before and after the set, which of `offsets` [s] is to its tick.

    Which of `offsets` after a frame's stamp a joint state was stamped, to a microsecond (the
    sim publishes one each tick, stamped when the tick ran; a frame's exposure ends at its
    tick), or None.
    """
    def found(frames):
        ticks = [stamp_of(m) for _, m in rig.joints]
        out = []
        for m in frames:
            s = stamp_of(m)
            hits = [d for d in offsets if any(abs(t - s - d) < 1e-6 for t in ticks)]
            out.append(hits[0] if len(hits) == 1 else tuple(hits) or None)
        return out

    before = rig.wait(rig.frames, 5)
    t = set_value(rig, effect)
    after = rig.wait(rig.frames, 5, after=t + PERIOD)
    rig.graph.spin_for(0.05)  # the joint states of their ticks
    return found(before), found(after)


def unambiguous(offsets):
    """
    Return the offsets that name one tick, checking that most do.

    A tick stamped late can land at another offset of `offsets` too (seen once in a
    fresh-clone CI run: a joint state at the frame's stamp as well as at its tick); such a
    frame tells nothing.
    """
    clear = [d for d in offsets if not isinstance(d, tuple)]
    assert len(clear) >= 3, offsets
    return clear


def exposure_time(effect, graph):
    """Stamped at the middle of an exposure of the new length: half of it before its end."""
    half = effect.value / 2
    before, after = stamp_offsets(SimRig(graph, effect.base), effect, (0.0, half))
    assert set(unambiguous(before)) == {0.0} and set(unambiguous(after)) == {half}, (
        before, after)
    return {}


def stamp_at(effect, graph):
    """Stamped at the start of the 8 ms exposure instead of its middle."""
    before, after = stamp_offsets(SimRig(graph, effect.base), effect, (0.004, 0.008))
    assert set(unambiguous(before)) == {0.004} and set(unambiguous(after)) == {0.008}, (
        before, after)
    return {}


# -- the window ----------------------------------------------------------------------------
def window_switch(rig, effect, roi):
    """Set `effect` and then camera.roi = roi; return (frames before, after, the gap [s])."""
    before = rig.wait(rig.frames, 3)
    if effect.name != 'camera.roi':
        set_value(rig, effect)
    result = rig.sim.set_parameters([Parameter('camera.roi', value=roi)])[0]
    assert result.successful, result.reason
    t = rig.now()
    after = rig.wait(rig.frames, 3, after=t)
    stamps = sorted(stamp_of(m) for _, m in rig.frames)
    gap = min(s for s in stamps if s > t) - max(s for s in stamps if s <= t)
    return before, after, gap


def camera_roi(effect, graph):
    """
    Check that the frames show the new window: its size, the marker moved by its offset.

    The window alone is rendered, exactly as the same pixels of the whole sensor (the marker's
    centroid to 0.02 px), after a gap of sim.roi_switch_time without frames.
    """
    from sensor_msgs.msg import CameraInfo

    rig = SimRig(graph, effect.base)
    infos = graph.collect(CameraInfo, '/camera/camera_info')
    before, after, gap = window_switch(rig, effect, effect.value)
    x, y, w, h = effect.value
    image = image_to_numpy(after[0])
    assert image.shape == (h, w), image.shape
    c0, c1 = centroid(image_to_numpy(before[-1])), centroid(image)
    assert math.dist((c1[0] + x, c1[1] + y), c0) < 0.02, (c0, c1)
    roi = [m.roi for _, m in infos if stamp_of(m) == stamp_of(after[0])][0]
    assert (roi.x_offset, roi.y_offset, roi.width, roi.height) == tuple(effect.value)
    switch = rig.sim.p['sim.roi_switch_time']
    assert switch <= gap < switch + 0.1, gap  # + a frame period and the renderer's rebuild
    return {'gap_s': gap}


def roi_switch_time(effect, graph):
    """Check that a longer reconfiguration leaves that much longer without frames."""
    before, after, gap = window_switch(SimRig(graph, effect.base), effect, [32, 24, 64, 48])
    assert effect.value <= gap < effect.value + 0.1, gap
    return {'gap_s': gap}


# -- the target's path ----------------------------------------------------------------------
def path_after(rig, effect, seconds=0.4, at_least=5):
    """
    Return (/sim/target points before, (stamp, x, y) after, (clock before, after the set)).

    After: the points stamped from a frame after the set to `seconds` after it.
    """
    before = [m.point for m in rig.wait(rig.targets, 5)]
    lo = rig.now()
    hi = set_value(rig, effect)
    rig.wait(rig.targets, 1, after=hi + seconds)
    after = [(stamp_of(m), m.point.x, m.point.y) for _, m in rig.targets
             if hi + PERIOD < stamp_of(m) <= hi + seconds]
    assert len(after) >= at_least, after
    return before, after, (lo, hi)


def on_circle(effect, graph):
    """Every point of the target after the set is on the circle of the new centre/radius."""
    rig = SimRig(graph, effect.base)
    settings = {'target.center': [0.1, 0.0], 'target.radius': 0.03, **effect.base,
                effect.name: effect.value}
    (cx, cy), r = settings['target.center'], settings['target.radius']
    before, after, _ = path_after(rig, effect, 0.2)
    assert any(abs(math.hypot(p.x - cx, p.y - cy) - r) > 1e-3 for p in before)
    assert all(abs(math.hypot(x - cx, y - cy) - r) < 1e-9 for _, x, y in after), after[:3]
    return {}


def speed(effect, graph):
    """Along a straight segment: the new speed, from the points and their stamps."""
    rig = SimRig(graph, effect.base)
    _, after, _ = path_after(rig, effect, 0.3, at_least=2)
    (t0, x0, _), (t1, x1, _) = after[0], after[-1]
    measured = (x1 - x0) / (t1 - t0)
    assert abs(measured - effect.value) < 1e-6, measured
    return {'speed_m_s': measured}


def waypoints(effect, graph):
    """Check the new segment from its start at the set: x = 0.05 m, y = 0.1 m + 0.05 m/s t."""
    rig = SimRig(graph, effect.base)
    _, after, (lo, hi) = path_after(rig, effect, 0.3)
    for t, x, y in after:
        assert x == 0.05, x
        # The path starts over inside the set, between `lo` and `hi` on the sim's clock.
        assert t - hi - 1e-6 <= (y - 0.1) / 0.05 <= t - lo + 1e-6, (t - lo, t - hi, y)
    return {}


def acceleration(effect, graph):
    """Check that the new segment starts from rest, its speed rising at the new rate."""
    rig = SimRig(graph, effect.base)
    _, after, _ = path_after(rig, effect, 0.3)
    ramp = [p for p in after if p[1] < 0.8 * 0.5 * 0.2**2 / effect.value]  # before cruising
    times = [(a[0] + b[0]) / 2 for a, b in zip(ramp, ramp[1:])]
    speeds = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(ramp, ramp[1:])]
    slope = float(np.polyfit(times, speeds, 1)[0])
    # exact for the path's parabola (stamps are rounded to nanoseconds)
    assert len(speeds) >= 5 and abs(slope - effect.value) < 1e-3 * effect.value, slope
    return {'acceleration_m_s2': slope}


def dwell(effect, graph):
    """
    Check that in static mode the target jumps between its two points every `dwell` s.

    Each jump lies between the last frame before it and the first after it; one start time
    must put the k-th jump at start + k * dwell inside every such interval.
    """
    rig = SimRig(graph, effect.base)
    _, after, _ = path_after(rig, effect, 0.5)
    brackets = [(a[0], b[0]) for a, b in zip(after, after[1:]) if a[1:] != b[1:]]
    assert len(brackets) >= 6, f'{len(brackets)} jumps in 0.5 s'
    latest_start = max(a - k * effect.value for k, (a, _) in enumerate(brackets))
    earliest_end = min(b - k * effect.value for k, (_, b) in enumerate(brackets))
    assert latest_start < earliest_end, brackets
    return {'jumps': len(brackets)}


def loop(effect, graph):
    """Not looping: after one pass (0.1 s) the target stays at the last waypoint."""
    rig = SimRig(graph, effect.base)
    before, after, (_, hi) = path_after(rig, effect, 0.4)
    assert len({round(p.x, 6) for p in before}) > 1
    late = [(x, y) for t, x, y in after if t > hi + 0.15]
    assert late and all(p == (0.01, 0.0) for p in late), late[:3]
    return {}


def mode(effect, graph):
    """Check static -> circle: the target runs the default circle ((0.1, 0), 0.03 m)."""
    return on_circle(effect, graph)


# -- the stages -----------------------------------------------------------------------------
def motion(rig, move=0.2, seconds=1.0):
    """Command stage 1 `move` rad on and return (stamp, position 1) of the joint states after."""
    start = rig.wait(rig.joints, 3)[-1].position
    since = rig.now()
    rig.hold((start[0] + move, start[1]))
    rig.graph.spin_for(seconds)
    return [(stamp_of(m), m.position[0]) for _, m in rig.joints if stamp_of(m) > since]


def max_velocity(effect, graph):
    """Check that a 0.2 rad move runs at the new velocity limit (positions 50 ms apart)."""
    rig = SimRig(graph, effect.base)
    set_value(rig, effect)
    track = motion(rig)
    speeds = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(track, track[10:])]
    limit = math.radians(effect.value)
    # one encoder count over 50 ms: 2 mrad/s
    assert limit * 0.97 < max(speeds) < limit * 1.01 + 2 * COUNT / 0.05, (max(speeds), limit)
    return {'peak_deg_s': math.degrees(max(speeds))}


def max_acceleration(effect, graph):
    """Check that a move's speed ramps at the new acceleration (a parabola fitted)."""
    rig = SimRig(graph, effect.base)
    set_value(rig, effect)
    track = motion(rig, move=0.5, seconds=1.3)
    x0 = track[0][1]
    amax = math.radians(effect.value)
    # Accelerating until half way (a triangular move: 0.5 rad never reaches 150 deg/s).
    moving = [(t, x - x0) for t, x in track if 0.002 < x - x0 < 0.2]
    t = np.array([p[0] for p in moving])
    x = np.array([p[1] for p in moving])
    fitted = 2.0 * float(np.polyfit(t - t[0], x, 2)[0])
    # measured within 1 % (the encoder's quantisation; 1.6 % from 3 points); bound 5 %
    assert len(moving) >= 8 and abs(fitted - amax) < 0.05 * amax, (len(moving), fitted, amax)
    return {'acceleration_deg_s2': math.degrees(fitted)}


def command_timeout(effect, graph):
    """Check a command stamped 0.5 s ago: refused under 0.25 s, followed under 1 s."""
    rig = SimRig(graph, effect.base)
    start = rig.wait(rig.joints, 3)[-1].position
    goal = (start[0] + 0.3, start[1])
    rig.command(goal, stamp=rig.now() - 0.5)
    rig.graph.spin_for(0.3)
    stayed = rig.wait(rig.joints, 1, after=rig.now() - 0.01)[0].position
    assert stayed[0] == start[0], (start, stayed)
    set_value(rig, effect)
    rig.command(goal, stamp=rig.now() - 0.5)
    rig.graph.spin_for(0.6)
    moved = rig.wait(rig.joints, 1, after=rig.now() - 0.01)[0].position
    assert abs(moved[0] - goal[0]) < 0.01, (moved, goal)
    return {}


LINE = {'target.mode': 'waypoints', 'target.waypoints': [0.0, 0.0, 1.0, 0.0],
        'target.loop': False}
CIRCLE = {'target.mode': 'circle'}

# (parameter, new value, base overrides, observe function)
SIM = [
    ('sim.noise_sigma', 6.0, {}, noise_sigma),
    ('sim.exposure_time', 0.008, {}, exposure_time),
    ('sim.stamp_at', 'start', {'sim.exposure_time': 0.008}, stamp_at),
    # a window that fits the 64 x 48 sensor of the other tests too, the marker moved into it
    ('camera.roi', [16, 8, 48, 32], {'target.waypoints': list(marker_point((40.0, 24.0)))},
     camera_roi),
    ('sim.roi_switch_time', 0.4, {}, roi_switch_time),
    ('motor.max_velocity_deg', 20.0, {}, max_velocity),
    ('motor.max_acceleration_deg', 100.0, {}, max_acceleration),
    ('motor.command_timeout', 1.0, {}, command_timeout),
    ('target.mode', 'circle', {}, mode),
    ('target.waypoints', [0.05, 0.1, 0.05, 0.3], {**LINE, 'target.speed': 0.05}, waypoints),
    ('target.speed', 0.2, {**LINE, 'target.speed': 0.05}, speed),
    ('target.acceleration', 0.5, {**LINE, 'target.speed': 0.2}, acceleration),
    ('target.dwell', 0.05, {'target.waypoints': [0.1, 0.0, 0.12, 0.0]}, dwell),
    ('target.center', [0.05, 0.02], CIRCLE, on_circle),
    ('target.radius', 0.01, CIRCLE, on_circle),
    ('target.loop', False,
     {'target.mode': 'waypoints', 'target.waypoints': [0.0, 0.0, 0.01, 0.0],
      'target.speed': 0.1}, loop),
    ('errors.focal_length', 0.001, {}, moves_marker),
    ('errors.principal_point', [4.0, -3.0], {}, principal_point),
    ('errors.wedge_angle_deg', 0.5, {}, moves_marker),
    ('errors.refractive_index', 0.02, {}, moves_marker),
    ('errors.plane_separation', 0.02, {}, moves_marker),
    ('errors.sensor_to_prism', 0.03, {}, moves_marker),
    ('errors.camera_rotation_deg', [0.0, 0.0, 3.0], {}, roll),
    ('errors.camera_offset', [0.005, 0.0], {}, moves_marker),
    ('errors.axis_tilt_deg', [2.0, -2.0, 2.0, 2.0], {}, moves_marker),
    ('errors.face_tilt_deg', [0.5, 0.0, 0.0, 0.0], {}, moves_marker),
    ('errors.target_distance', 0.05, {}, target_distance),
    ('errors.encoder_offset_deg', [10.0, -3.0], {}, encoder_offset),
    ('errors.distortion', [2.0, 0.0, 0.0, 0.0, 0.0], {}, distortion),
    ('errors.encoder_periodic_deg', [1.0, 0.5], {}, encoder_periodic),
    ('errors.encoder_periodic_phase_deg', [90.0, -45.0],
     {'errors.encoder_periodic_deg': [1.0, 1.0]}, encoder_periodic),
    ('errors.backlash_deg', [4.0, 3.0], {}, backlash),
    ('errors.detection_noise', 2.0, {}, detection_noise),
]
