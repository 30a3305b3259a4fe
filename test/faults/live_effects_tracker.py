"""
The tracker's settable parameters: a new value set while it runs, and what changes.

One function per parameter, each driving a `live_rigs.TrackerRig`: the same frames and
joint states go to `live` and `control` in lockstep, first with both at the old value (and
they must do exactly the same: the check that the rig is deterministic), then with the new
value set on `live` only.  What the two publish afterwards is compared; the checks name the
property that the value must produce (a command stamp, a clipped feed-forward, a WARN on
/diagnostics, an observation that finds no marker, a search that dwells longer), derived
here from the inputs, not from the node's own figures.

Where a new value restarts the target estimate (any estimator setting does), `control`
gets at the same frame a change of an estimator setting its estimator does not use, so
both restart there and what differs afterwards is the value itself.

Test code only; `EFFECTS` is read by test_live_parameters.py.
"""

import math
import re

from live_rigs import (
    FRAME,
    Marker,
    same_record,
    seconds_of,
    Step,
    TrackerRig,
)
from rclpy.parameter import Parameter

ONE_SHOT_TEXTS = {'one adjustment', 'adjusting', 'holding after one adjustment', 'prisms moving'}
STATIC_AT = (38.0, 28.0)  # [px] 7.9 px from the principal point (31.5, 23.5)
DIM, BRIGHT = 140, 255  # [DN] two markers: contrast 100 and 215 over the background
SEARCHING = 4  # TrackerObservation.STATUS_SEARCHING
EPS = 1e-6  # [s] stamps are rounded to nanoseconds, the frame times summed in floats


def moving(k0, n, jump_at=None, jump=(8.0, 0.0)):
    """
    Return frames k0 .. k0 + n - 1 of a marker moving 0.6, 0.3 px a frame.

    From frame `jump_at` on it is `jump` px further (a manoeuvre).
    """
    steps = []
    for k in range(k0, k0 + n):
        du, dv = jump if jump_at is not None and k >= jump_at else (0.0, 0.0)
        steps.append(Step((Marker(14.0 + 0.6 * k + du, 18.0 + 0.3 * k + dv),)))
    return steps


def static(n, at=STATIC_AT, velocity=(0.0, 0.0), **marker):
    return [Step((Marker(at[0], at[1], **marker),), velocity)] * n


def absent(n):
    return [Step(())] * n


def set_one(node, name, value):
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert result.successful, f'{name} = {value!r} refused: {result.reason}'


def fastest(command) -> float:
    return max(abs(command.prism1_velocity), abs(command.prism2_velocity))


def command_stamp(record) -> float:
    return seconds_of(record.command.header.stamp)


def case(effect, graph, before, after, stage='fixed', control=None, pace=0.0):
    """
    Run `before` on both nodes, set the value on `live`, run `after`.

    `control` (a dict) is set on the control node at the same time.  Return the rig and the
    records before and after, per node; the ones before must be the same for both.
    """
    rig = TrackerRig(graph, effect.base, stage)
    a = rig.run(before, pace)
    differ = [i for i, (x, y) in enumerate(zip(a['live'], a['control'])) if not same_record(x, y)]
    assert not differ, f'live and control differ before any set, at frames {differ}'
    set_one(rig.live, effect.name, effect.value)
    for name, value in (control or {}).items():
        set_one(rig.control, name, value)
    if effect.name == 'tracker.debug_image':
        assert rig.debug_image_matched(), 'no subscriber met the new debug image publisher'
    b = rig.run(after, pace)
    return rig, a, b


def first_difference(b) -> int | None:
    return next(
        (i for i, (x, y) in enumerate(zip(b['live'], b['control'])) if not same_record(x, y)),
        None,
    )


def command_difference(x, y) -> float:
    """Largest difference of two commands' angles [rad] and velocities [rad/s]."""
    cx, cy = x.command, y.command
    return max(
        abs(cx.prism1_angle - cy.prism1_angle), abs(cx.prism2_angle - cy.prism2_angle),
        abs(cx.prism1_velocity - cy.prism1_velocity), abs(cx.prism2_velocity - cy.prism2_velocity),
    )


# -- the tracking law -----------------------------------------------------------------------
def mode(effect, graph):
    """one_shot: adjustments at rest without feed-forward instead of every frame with it."""
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 24))
    texts = [r.obs.status_text for r in b['live']]
    assert set(texts) <= ONE_SHOT_TEXTS and 'one adjustment' in texts, texts
    assert all(fastest(r.command) == 0.0 for r in b['live'])
    assert {r.obs.status_text for r in b['control']} == {'ok'}
    assert min(fastest(r.command) for r in b['control'][1:]) > 0.0
    return {'adjustments': texts.count('one adjustment')}


def method(effect, graph):
    """
    Check first-order: the approximate solution.

    Its residual on the plane is far above the tolerance the exact solver keeps
    (solver.tolerance = 1e-7 m).
    """
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 12))
    live = [r.obs.solver_residual for r in b['live']]
    control = [r.obs.solver_residual for r in b['control']]
    assert max(control) <= 1e-7 and min(live) > 1e-5, (
        f'residuals [m]: live {min(live):.3g} .. {max(live):.3g}, control <= {max(control):.3g}'
    )
    return {'residual_m': min(live)}


def estimator_value(effect, graph, sibling, jump_at=None):
    """
    Check that the commands differ from the next frame on, by the value alone.

    The estimate restarts in both at the set (`sibling`: an estimator setting control's
    estimator does not use), so the first frame after it is the same in both; with `jump_at`
    they differ from that manoeuvre on, and not before.
    """
    k0 = 12
    _, _, b = case(effect, graph, moving(0, k0), moving(k0, 24, jump_at), control=sibling)
    first = first_difference(b)
    expected = 1 if jump_at is None else jump_at - k0
    assert first == expected, f'first frame that differs: {first}, expected {expected}'
    size = command_difference(b['live'][first], b['control'][first])
    assert size > 1e-9, size
    return {'first_difference': first, 'command_difference': size}


def velocity_window(effect, graph):
    """0 s: the line holds the newest point only, so no velocity and no feed-forward."""
    sibling = {'tracker.estimator_noise_px': 1.0}
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 16), control=sibling)
    assert all(fastest(r.command) == 0.0 for r in b['live'])
    assert min(fastest(r.command) for r in b['control'][1:]) > 0.0
    return {'control_feed_forward': min(fastest(r.command) for r in b['control'][1:])}


def feed_forward(effect, graph):
    """Check false: the located target at the frame's exposure time, without velocity."""
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 12))
    for r in b['live']:
        assert fastest(r.command) == 0.0 and abs(command_stamp(r) - r.t) < EPS
    for r in b['control'][1:]:
        assert fastest(r.command) > 0.0 and abs(command_stamp(r) - r.now - 0.005) < EPS
    return {}


def command_latency(effect, graph):
    """Every command is stamped for the node's clock plus the new latency."""
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 12))
    for name, latency in (('live', effect.value), ('control', 0.005)):
        lags = [command_stamp(r) - r.now for r in b[name]]
        assert all(abs(lag - latency) < EPS for lag in lags), (name, lags)
    return {}


def max_prediction(effect, graph):
    """
    Check that frames processed 10 ms after exposure (+ 5 ms latency) are now too late.

    No new command: the last one held (no feed-forward), and the reason observed.
    """
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 12))
    for r in b['live']:
        assert 'tracker.max_prediction = 0.005 s: no new command' in r.obs.status_text
        assert fastest(r.command) == 0.0
    assert {r.obs.status_text for r in b['control']} == {'ok'}
    return {}


def new_target_px(effect, graph):
    """Check a 6 px jump at rest: a new adjustment with 3 px, held with 50 px."""
    p1, p2 = STATIC_AT, (STATIC_AT[0] - 6.0, STATIC_AT[1])
    _, a, b = case(effect, graph, static(16, p1), static(4, p1) + static(12, p2))
    held = (a['live'][-1].command.prism1_angle, a['live'][-1].command.prism2_angle)
    assert [r.obs.status_text for r in b['live']].count('one adjustment') == 0
    assert all((r.command.prism1_angle, r.command.prism2_angle) == held for r in b['live'])
    assert [r.obs.status_text for r in b['control']].count('one adjustment') == 1
    return {}


def settle_velocity(effect, graph):
    """Stages reported at 1 deg/s: moving below 0.5 deg/s, at rest below 5 deg/s."""
    w = (math.radians(1.0), 0.0)
    _, _, b = case(effect, graph, static(6, velocity=w), static(6, velocity=w))
    assert b['live'][0].obs.status_text == 'one adjustment' and b['live'][0].command
    assert all(r.obs.status_text == 'prisms moving' and r.command is None for r in b['control'])
    return {}


def settle_time(effect, graph):
    """After the adjustment for a new target, 'adjusting' lasts settle_time."""
    p2 = (STATIC_AT[0] - 6.0, STATIC_AT[1])
    _, _, b = case(effect, graph, static(12), static(40, p2))
    figures = {}
    for name, wait in (('live', effect.value), ('control', 0.2)):
        records = b[name]
        assert records[0].obs.status_text == 'one adjustment'
        done = next(r for r in records[1:] if r.obs.status_text != 'adjusting')
        waited = done.t - records[0].t
        assert wait - EPS <= waited <= wait + FRAME + EPS, (name, waited)
        figures[f'{name}_adjusting_s'] = waited
    return figures


def lost_hold_time(effect, graph):
    """Without the marker, the search starts lost_hold_time after it was last seen."""
    _, a, b = case(effect, graph, static(8), absent(24))
    figures = {}
    for name, hold in (('live', effect.value), ('control', 0.1)):
        first = next(r for r in b[name] if r.obs.status == SEARCHING)
        since = first.t - a[name][-1].t
        assert hold - EPS < since <= hold + FRAME + EPS, (name, since)
        figures[f'{name}_search_after_s'] = since
    return figures


def search_time(effect, graph):
    """Check that the search ends (lost, 'search ended') search_time after it started."""
    _, a, b = case(effect, graph, static(8), absent(24))
    ended = [r for r in b['live'] if 'search ended' in r.obs.status_text]
    assert ended, f'the search never ended: {b["live"][-1].obs.status_text!r}'
    since = ended[0].t - a['live'][-1].t
    assert 0.1 + effect.value - EPS < since <= 0.1 + effect.value + FRAME + EPS, since
    assert not any('search ended' in r.obs.status_text for r in b['control'])
    return {'search_ended_after_s': since}


def searched_before(n=8):
    """Return frames of a marker never seen (searched for), then seen: a search was made."""
    return absent(n) + static(6)


def looks(records):
    """Run lengths of equal commanded angles over the frames that search, complete runs."""
    runs, last = [], None
    for r in records:
        if r.obs.status != SEARCHING:
            continue
        angles = (r.command.prism1_angle, r.command.prism2_angle)
        if angles == last:
            runs[-1][1] += 1
        else:
            runs.append([angles, 1])
        last = angles
    return runs[1:-1]  # the first and last may be cut


def search_dwell_frames(effect, graph):
    """Check that the search looks dwell_frames frames at each look (the stage there)."""
    _, _, b = case(effect, graph, searched_before(), absent(40), stage='follow')
    figures = {}
    for name, dwell in (('live', effect.value), ('control', 2)):
        runs = [n for _, n in looks(b[name])]
        assert len(runs) >= 3 and set(runs) == {dwell}, (name, runs)
        figures[f'{name}_frames_per_look'] = runs[0]
    return figures


def coverage(record) -> tuple[int, float]:
    found = re.search(r'look (\d+), (\d+)% of the field of regard', record.obs.status_text)
    assert found, record.obs.status_text
    return int(found[1]), float(found[2])


def search_margin_px(effect, graph):
    """Check a wider margin: smaller footprints, less of the field seen in as many looks."""
    _, _, b = case(effect, graph, searched_before(), absent(40), stage='follow')
    live, control = coverage(b['live'][-1]), coverage(b['control'][-1])
    assert live[0] == control[0] and live[1] < control[1], (live, control)
    return {'looks': live[0], 'live_coverage_pct': live[1], 'control_coverage_pct': control[1]}


def max_acceleration(effect, graph):
    """
    Check that slow stages make far looks dear.

    The search's first look after the set is near where the stages stand, where fast ones
    (1e7 deg/s^2, 36000 deg/s: any move costs less than the dwell) take the look that sees
    most, wherever it is.
    """
    _, _, b = case(effect, graph, searched_before(), absent(12), stage='follow')
    move = {}
    for name in ('live', 'control'):
        first = next(r for r in b[name] if r.obs.status == SEARCHING)
        move[name] = max(abs(first.command.prism1_angle - first.angles[0]),
                         abs(first.command.prism2_angle - first.angles[1]))
    assert move['live'] < 0.5 * move['control'], move
    return {f'{k}_first_move_rad': v for k, v in move.items()}


def warn_error_px(effect, graph):
    """Check a steady 7.9 px error: OK on /diagnostics under 10 px, WARN over 1 px."""
    rig, _, b = case(effect, graph, static(10), static(40))
    last = {name: rig.statuses(name, since=b[name][0].t)[-1] for name in ('live', 'control')}
    assert last['live'].level == b'\x01' and 'tracker.warn_error_px = 1' in last['live'].message
    assert last['control'].level == b'\x00', last['control'].message
    return {}


def max_velocity(effect, graph):
    """Check that the feed-forward is scaled onto the new limit, and WARN says so."""
    limit = math.radians(effect.value)
    rig, _, b = case(effect, graph, moving(0, 12), moving(12, 36))
    clipped = 0
    for live, control in zip(b['live'], b['control']):
        need = fastest(control.command)
        assert fastest(live.command) <= limit * (1 + 1e-9)
        if need > limit:
            clipped += 1
            scale = limit / need
            assert math.isclose(live.command.prism1_velocity,
                                control.command.prism1_velocity * scale, rel_tol=1e-9)
            assert math.isclose(live.command.prism2_velocity,
                                control.command.prism2_velocity * scale, rel_tol=1e-9)
            assert f'motors give {effect.value:.0f} deg/s' in live.obs.status_text
    assert clipped >= len(b['live']) // 2, clipped
    last = rig.statuses('live', since=b['live'][0].t)[-1]
    assert last.level == b'\x01' and f'motor.max_velocity_deg is {effect.value:g}' in (
        last.message
    ), last.message
    return {'clipped_frames': clipped}


def encoder_offset(effect, graph):
    """Angles read = encoder + offset; commands go out in encoder angles."""
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 8))
    for name, offset in (('live', effect.value), ('control', [0.0, 0.0])):
        d1, d2 = (math.radians(x) for x in offset)
        for r in b[name]:
            assert abs(r.obs.prism1_angle - r.angles[0] - d1) < 1e-12
            assert abs(r.obs.prism2_angle - r.angles[1] - d2) < 1e-12
            assert abs(r.obs.command_prism1_angle - r.command.prism1_angle - d1) < 1e-12
            assert abs(r.obs.command_prism2_angle - r.command.prism2_angle - d2) < 1e-12
    return {}


def solver_tolerance(effect, graph):
    """Check a looser tolerance: the solver stops earlier, its residual within the new one."""
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 12))
    live = [r.obs for r in b['live']]
    control = [r.obs for r in b['control']]
    assert all(o.solver_residual <= effect.value for o in live)
    assert sum(o.solver_iterations for o in live) < sum(o.solver_iterations for o in control)
    assert max(o.solver_residual for o in live) > max(o.solver_residual for o in control)
    return {'iterations_live': sum(o.solver_iterations for o in live),
            'iterations_control': sum(o.solver_iterations for o in control)}


def solver_max_iterations(effect, graph):
    """One iteration: the solver stops there (the exact one needs two here)."""
    _, _, b = case(effect, graph, moving(0, 12), moving(12, 12))
    live = [r.obs for r in b['live']]
    control = [r.obs for r in b['control']]
    assert max(o.solver_iterations for o in live) <= effect.value, (
        f'iterations: {[o.solver_iterations for o in live]}')
    assert max(o.solver_iterations for o in control) > effect.value
    return {'residual_live_m': max(o.solver_residual for o in live)}


# -- the detector --------------------------------------------------------------------------
def not_detected(effect, graph):
    """Check that the marker (area 45 px, fill ratio 0.92, contrast 160) is not found."""
    _, _, b = case(effect, graph, static(6), static(6))
    assert not any(r.obs.detected for r in b['live'])
    assert all(r.obs.detected for r in b['control'])
    return {}


def roi_half_size(effect, graph):
    """
    Check a window of 8 px against one of 160 px (the whole frame).

    A dim marker where the last one was, a bright one far off: in the whole frame the bright
    one sets the level and wins; a window of 8 px finds the dim one.
    """
    dim = Marker(20.0, 20.0, level=DIM)
    bright = Marker(48.0, 30.0, level=BRIGHT)
    _, _, b = case(effect, graph, [Step((dim,))] * 6, [Step((dim, bright))] * 6)
    for name, want in (('live', dim), ('control', bright)):
        for r in b[name]:
            assert r.obs.detected and math.hypot(r.obs.u - want.u, r.obs.v - want.v) < 0.3, (
                name, r.obs.u, r.obs.v)
    return {}


# -- the debug image -----------------------------------------------------------------------
def images_after(rig, name, t):
    """Return the debug images of the frames exposed at or after t."""
    return [m for _, m in rig.images[name] if seconds_of(m.header.stamp) >= t - EPS]


def debug_image(effect, graph):
    """On: the processed frames, annotated, on tracker/debug_image."""
    rig, _, b = case(effect, graph, static(3), static(4))
    assert graph.spin_until(lambda: images_after(rig, 'live', b['live'][0].t), 2.0)
    image = images_after(rig, 'live', b['live'][0].t)[-1]
    assert (image.encoding, image.width, image.height) == ('bgr8', 64, 48)
    assert not rig.images['control']
    return {'images': len(rig.images['live'])}


def debug_image_rate(effect, graph):
    """At 0.1 Hz none follows within 10 s; at 60 Hz one a frame (frames 25 ms apart)."""
    rig, _, b = case(effect, graph, static(3), static(8), pace=0.025)
    graph.spin_for(0.1)
    after = {name: len(images_after(rig, name, b[name][0].t)) for name in ('live', 'control')}
    assert after['live'] == 0 and after['control'] >= 4, after
    return after


# (parameter, new value, base overrides, observe function, keyword arguments)
TRACKER = [
    ('tracker.mode', 'one_shot', {}, mode, {}),
    ('tracker.method', 'first-order', {}, method, {}),
    ('tracker.estimator', 'line_fit', {}, estimator_value,
     {'sibling': {'tracker.velocity_window': 0.3}}),
    ('tracker.estimator_noise_px', 5.0, {}, estimator_value,
     {'sibling': {'tracker.velocity_window': 0.3}}),
    ('tracker.jerk_density', 1e4, {}, estimator_value,
     {'sibling': {'tracker.velocity_window': 0.3}}),
    ('tracker.estimator_gate', 1e6, {}, estimator_value,
     {'sibling': {'tracker.velocity_window': 0.3}, 'jump_at': 24}),
    ('tracker.velocity_window', 0.0, {'tracker.estimator': 'line_fit'}, velocity_window, {}),
    ('tracker.maneuver_threshold', 1.0, {'tracker.estimator': 'line_fit'}, estimator_value,
     {'sibling': {'tracker.estimator_noise_px': 1.0}, 'jump_at': 24}),
    ('tracker.feed_forward', False, {}, feed_forward, {}),
    ('tracker.command_latency', 0.05, {}, command_latency, {}),
    ('tracker.max_prediction', 0.005, {}, max_prediction, {}),
    ('tracker.new_target_px', 50.0, {'tracker.mode': 'one_shot'}, new_target_px, {}),
    ('tracker.settle_velocity_deg', 5.0, {'tracker.mode': 'one_shot'}, settle_velocity, {}),
    ('tracker.settle_time', 1.0, {'tracker.mode': 'one_shot'}, settle_time, {}),
    ('tracker.lost_hold_time', 0.45, {'tracker.search_margin_px': 4.0}, lost_hold_time, {}),
    ('tracker.search_time', 0.2, {'tracker.search_margin_px': 4.0}, search_time, {}),
    ('tracker.search_dwell_frames', 5, {'tracker.search_margin_px': 4.0}, search_dwell_frames,
     {}),
    ('tracker.search_margin_px', 16.0, {'tracker.search_margin_px': 4.0}, search_margin_px, {}),
    ('tracker.warn_error_px', 1.0, {}, warn_error_px, {}),
    ('motor.max_velocity_deg', 2.0, {}, max_velocity, {}),
    ('motor.max_acceleration_deg', 1.0,
     {'tracker.search_margin_px': 4.0, 'motor.max_velocity_deg': 36000.0,
      'motor.max_acceleration_deg': 1e7}, max_acceleration, {}),
    ('motor.encoder_offset_deg', [2.0, -1.0], {}, encoder_offset, {}),
    ('solver.tolerance', 1e-3, {}, solver_tolerance, {}),
    ('solver.max_iterations', 1, {}, solver_max_iterations, {}),
    ('detector.min_area', 80.0, {}, not_detected, {}),
    ('detector.max_area', 40.0, {}, not_detected, {}),
    ('detector.min_contrast', 180.0, {}, not_detected, {}),
    ('detector.min_fill_ratio', 0.95, {}, not_detected, {}),
    ('detector.roi_half_size', 8, {}, roi_half_size, {}),
    ('tracker.debug_image', True, {}, debug_image, {}),
    ('tracker.debug_image_rate', 0.1,
     {'tracker.debug_image': True, 'tracker.debug_image_rate': 60.0}, debug_image_rate, {}),
]
