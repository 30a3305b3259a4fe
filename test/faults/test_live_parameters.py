"""
Parameters set while the nodes run (`ros2 param set`), in process.

Every settable spec of every node refuses every bad value of test_parameter_faults'
`bad_values` with a reason naming the parameter and what is allowed, and keeps its value; it
takes a new valid value (its entry in EFFECTS, never the value it has) and, for a float, an
integer, and reads back what was set.  Every read-only spec (the geometry, ports, rates)
refuses any set.

And every settable spec changes what its node does: EFFECTS holds one entry per node and
settable parameter, with the new value and the function that sets it on the running node
and checks what then differs in what the node publishes, commands or drives
(live_effects_tracker.py, live_effects_sim.py, live_effects_devices.py; each says what it
observes).  A settable parameter without an entry fails
`test_every_settable_parameter_has_an_effect_test`.

Each case records its figures (suite.record_figure).
"""

from collections.abc import Callable
from dataclasses import dataclass, field
import importlib
import math
from typing import Any

from faultlib import InProcess
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from suite import record_figure
import test_message_faults
import test_parameter_faults
from test_parameter_faults import (
    bad_values,
    base_values,
    build,
    close,
    collect,
    element,
    int_candidates,
    is_float,
    NODES,
    same,
)

# The effects are checked in helper modules: their asserts are rewritten as a test module's
# (to say what differed when one fails), so they are imported once that is registered.
pytest.register_assert_rewrite(
    'live_rigs', 'live_effects_tracker', 'live_effects_sim', 'live_effects_devices'
)
live_effects_devices = importlib.import_module('live_effects_devices')
live_effects_sim = importlib.import_module('live_effects_sim')
live_effects_tracker = importlib.import_module('live_effects_tracker')

pytestmark = pytest.mark.graph

# Their fixtures: one Context per node class, a folder of frames for the camera node, a fake
# stage controller on a pty.
context = test_parameter_faults.context
image_folder = test_parameter_faults.image_folder
device = test_message_faults.device


@dataclass(frozen=True)
class Effect:
    """A settable parameter of a node, the new value to set and how its effect is checked."""

    node: str  # a key of test_parameter_faults.NODES
    name: str
    value: Any  # valid, not the node's value (its default or `base`'s)
    observe: Callable  # observe(effect, ...) -> figures; asserts the effect
    base: dict = field(default_factory=dict)  # overrides both the observation's nodes start with
    kwargs: dict = field(default_factory=dict)

    def __str__(self):
        return f'{self.node}:{self.name}'


EFFECTS = (
    [Effect('tracker', n, v, f, b, k) for n, v, b, f, k in live_effects_tracker.TRACKER]
    + [Effect('sim', n, v, f, b) for n, v, b, f in live_effects_sim.SIM]
    + [Effect(node, n, v, f, b) for node, n, v, b, f in live_effects_devices.DEVICES]
)
NEW_VALUE = {(e.node, e.name): e.value for e in EFFECTS}


def set_one(node, name, value):
    """Set one parameter as `ros2 param set` does; return the SetParametersResult."""
    return node.set_parameters([Parameter(name, value=value)])[0]


def plain(value):
    return list(value) if type(value).__name__ in ('array', 'ndarray', 'list') else value


def refusal_problems(spec, value, result):
    """Return what is wrong with `result` as the refusal of `value` for `spec` ([] if fine)."""
    if result.successful:
        return [f'{spec.name} = {value!r} was taken']
    reason = result.reason
    names_the_range = spec.allowed in reason or 'out of range' in reason
    if spec.name not in reason or not names_the_range:
        return [f'{spec.name} = {value!r}: reason {reason!r} lacks the name or the range']
    return []


def test_every_settable_parameter_has_an_effect_test():
    """Every settable spec of every node has one entry in EFFECTS, and nothing else has."""
    settable = {
        (node, spec.name)
        for node, (_, specs, _) in NODES.items()
        for spec in specs
        if not spec.read_only
    }
    table = [(e.node, e.name) for e in EFFECTS]
    twice = sorted({x for x in table if table.count(x) > 1})
    assert not twice, f'more than one entry: {twice}'
    missing, extra = sorted(settable - set(table)), sorted(set(table) - settable)
    assert not missing, f'settable parameters without an effect test: {missing}'
    assert not extra, f'entries for parameters that are not settable: {extra}'
    record_figure('parameters_live_effects', settable=len(settable), effect_tests=len(table))


@pytest.mark.parametrize('name', list(NODES))
def test_every_spec_set_while_running_is_checked_or_read_only(name, context, image_folder):
    cls, specs, _ = NODES[name]
    node = build(cls, context(name), base_values(name, image_folder))
    assert not isinstance(node, str), node
    problems, bad, settable, read_only = [], 0, 0, 0
    try:
        for spec in specs:
            before = plain(node.get_parameter(spec.name).value)
            if spec.read_only:
                read_only += 1
                result = set_one(node, spec.name, before)
                if result.successful or 'read-only' not in result.reason:
                    problems.append(f'read-only {spec.name}: {result}')
                continue
            settable += 1
            for label, value in bad_values(spec):
                bad += 1
                try:
                    result = set_one(node, spec.name, value)
                except TypeError:  # rclpy cannot even express it (a mixed list)
                    continue
                problems += [f'[{label}] {x}' for x in refusal_problems(spec, value, result)]
                now = plain(node.get_parameter(spec.name).value)
                if not same(now, before):
                    problems.append(f'[{label}] {spec.name} changed to {now!r} though refused')
            new = NEW_VALUE.get((name, spec.name))
            if new is None:  # (test_every_settable_parameter_has_an_effect_test says so)
                problems.append(f'{spec.name}: no new value in EFFECTS')
                continue
            if same(plain(new), before):
                problems.append(f'{spec.name}: the new value {new!r} is the one it has')
            valid = [new]
            if is_float(element(spec)):  # an int; the nearest: the bounds may break a cross-check
                valid += int_candidates(spec, before)[:1]
            for value in valid:
                result = set_one(node, spec.name, value)
                now = plain(node.get_parameter(spec.name).value)
                wanted = (
                    ([float(x) for x in value] if spec.is_list else float(value))
                    if is_float(element(spec)) else plain(value)
                )
                if not result.successful:
                    problems.append(f'{spec.name} = {value!r} refused: {result.reason}')
                elif not same(now, wanted):
                    problems.append(f'{spec.name} = {value!r} reads back as {now!r}')
            if not set_one(node, spec.name, before).successful:
                problems.append(f'{spec.name}: the value it had, {before!r}, refused')
    finally:
        close(node)
        del node
        collect(cls)
    assert not problems, '\n'.join(problems)
    assert name == 'camera' or settable > 0
    record_figure(
        f'parameters_live_{name}', settable=settable, bad_values_refused=bad, read_only=read_only
    )


def test_values_that_do_not_fit_together_are_refused_while_running(context, image_folder):
    """Check the cross-checks on a set: refused naming both, nothing changed."""
    problems = []
    for name, param, value, words, kept in (
        ('tracker', 'detector.min_area', 70000.0, ['detector.max_area'], 30.0),
        ('sim', 'target.waypoints', [0.1, 0.0, 0.2], ["'target.waypoints'", 'even number'],
         [0.08, -0.05, 0.11, 0.0, 0.08, 0.05]),
        ('sim', 'sim.exposure_time', 0.05, ['1 / sim.camera_rate'], 0.0),
    ):
        cls = NODES[name][0]
        node = build(cls, context(name), base_values(name, image_folder))
        try:
            result = set_one(node, param, value)
            now = plain(node.get_parameter(param).value)
        finally:
            close(node)
            del node
            collect(cls)
        if result.successful or not all(w in result.reason for w in words) or now != kept:
            problems.append(f'{name} {param} = {value!r}: {result}, now {now!r}')
    assert not problems, '\n'.join(problems)


@pytest.fixture
def graph():
    g = InProcess()
    yield g
    g.close()


def compact(figures: dict) -> str:
    def text(x):
        if isinstance(x, float):
            return f'{x:.3g}'
        if isinstance(x, (list, tuple)):
            return '[' + ', '.join(text(v) for v in x) + ']'
        return str(x)

    return ' '.join(f'{k}={text(v)}' for k, v in figures.items()) or 'ok'


@pytest.mark.parametrize('effect', EFFECTS, ids=str)
def test_a_new_value_set_while_running_changes_what_the_node_does(effect, request):
    """
    Check that the new value, set on the running node, changes what it does as its entry says.

    See the observe function of the entry (live_effects_*.py) for what is compared with what.
    """
    if effect.node == 'motor':
        args = (request.getfixturevalue('device'), request.getfixturevalue('harness'))
    elif effect.node == 'camera':
        args = (request.getfixturevalue('graph'), request.getfixturevalue('image_folder'))
    else:
        args = (request.getfixturevalue('graph'),)
    figures = effect.observe(effect, *args, **effect.kwargs)
    record_figure(f'parameters_live_effects_{effect.node}', **{effect.name: compact(figures)})


def test_motor_limits_set_while_inactive_are_the_ones_configured(device, harness):
    h = harness(device.link, autostart=False)
    assert set_one(h.node, 'motor.max_velocity_deg', 60.0).successful
    assert set_one(h.node, 'motor.max_acceleration_deg', 1000.0).successful
    assert h.node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert device.device.limits.max_velocity == pytest.approx(math.radians(60.0))
    assert device.device.limits.max_acceleration == pytest.approx(math.radians(1000.0))
    # Feed-forward of /prisms/command is clamped at the new limit.
    assert h.node._commands.max_velocity == pytest.approx(math.radians(60.0))


def test_a_change_the_node_fails_to_apply_is_logged_not_a_crash(context):
    """A bug in a node's apply must not propagate out of the parameter service."""
    import rclpy
    from risley_core.config import ParamSpec
    from risley_ros.params import declare, serve_changes

    node = rclpy.create_node('apply_fails', context=context('tracker'))
    try:
        spec = ParamSpec('x.gain', 1.0, 'a gain', '', 0.0, 10.0, read_only=False)
        values = declare(node, [spec])
        failures = []

        def apply(changes):
            failures.append(changes)
            raise RuntimeError('broken')

        serve_changes(node, [spec], values, apply)
        result = set_one(node, 'x.gain', 2)
        assert result.successful and failures == [{'x.gain': 2.0}]
        assert values['x.gain'] == 2.0
    finally:
        node.destroy_node()
