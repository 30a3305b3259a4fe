"""
Bad parameters of every type: every ParamSpec of every node.

In process, the bad values are derived from each spec (a wrong type for its kind, just
outside its range, NaN and infinities, a list of the wrong length, a string that is not
one of its choices), given both as constructor overrides (what rclpy reads from the
override table) and as the text of `-p NAME:=VALUE` (what `check_startup_arguments`
reads): constructing the node must raise ParameterError naming the parameter and what
is allowed.  An integer is a valid value of a float parameter and must be taken.  One
Context per node class serves all cases: a failed construction leaves it usable (each
failed node is destroyed; checked by building a valid node after the failures).

As subprocesses, the installed executables with config/risley.yaml: a bad value from
`-p` or from a parameter file laid over it stops the node with exit status 2 and one
[FATAL] line (name, allowed range, source), never a traceback; valid values start it.

Each case records its figures (suite.record_figure).
"""

import gc
import math
import os
import select
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
import rclpy
from rclpy.lifecycle import LifecycleNode
from rclpy.parameter import Parameter
from risley_camera_node.camera_node import CAMERA_SPECS, CameraNode
from risley_core.config import GEOMETRY_SPECS, load_rcl_yaml, ParameterError
from risley_motor_node.motor_node import MotorNode
from risley_motor_node.parameters import SPECS as MOTOR_SPECS
from risley_ros.params import set_startup_arguments
from risley_sim_node.parameters import SPECS as SIM_SPECS
from risley_sim_node.sim_node import SimNode
from risley_tracker_node.parameters import SPECS as TRACKER_SPECS
from risley_tracker_node.tracker_node import TrackerNode
from suite import CONFIG, record_figure, ROOT

pytestmark = pytest.mark.graph

# Node class, its specs in declaration order, its node name (for `-p NODE:NAME:=...`).
NODES = {
    'sim': (SimNode, GEOMETRY_SPECS + SIM_SPECS, 'sim'),
    'tracker': (TrackerNode, GEOMETRY_SPECS + TRACKER_SPECS, 'tracker'),
    'motor': (MotorNode, MOTOR_SPECS, 'motor'),
    'camera': (CameraNode, GEOMETRY_SPECS + CAMERA_SPECS, 'camera'),
}
# A small sensor keeps the sim's renderer (built only after every declare) cheap.
W, H = 64, 48
SMALL_CAMERA = {
    'camera.width': W,
    'camera.height': H,
    'camera.principal_point': [(W - 1) / 2, (H - 1) / 2],
}
TOTALS: dict[str, dict[str, int]] = {}


def tally(case, **counts):
    """Add `counts` to the running totals of `case` and record them."""
    totals = TOTALS.setdefault(case, {})
    for key, value in counts.items():
        totals[key] = totals.get(key, 0) + value
    record_figure(case, **totals)


# -- bad values, derived from the spec -----------------------------------------------------
def element(spec):
    """Return the spec's scalar kind: its default, or for a list its first element."""
    if spec.is_list:
        return spec.default[0] if spec.default else 0.0
    return spec.default


def is_float(x):
    return isinstance(x, float)


def is_int(x):
    return isinstance(x, int) and not isinstance(x, bool)


def outside(spec, integer):
    """Values just outside the spec's finite bounds (and the infinities for floats)."""
    out = []
    if spec.low is not None and math.isfinite(spec.low):
        below = math.ceil(spec.low) - 1 if integer else math.nextafter(spec.low, -math.inf)
        out.append(('below low', below))
        if not integer:
            out.append(('-inf', -math.inf))
    if spec.high is not None and math.isfinite(spec.high):
        above = math.floor(spec.high) + 1 if integer else math.nextafter(spec.high, math.inf)
        out.append(('above high', above))
        if not integer:
            out.append(('inf', math.inf))
    return out


def scalar_bad_values(spec):
    d = spec.default
    if spec.choices is not None:
        first = spec.choices[0]
        return [
            ('not a choice', 'no_such_' + first),
            ('choice in other case', first.upper()),
            ('int', 1),
            ('bool', True),
            ('list', [first]),
        ]
    if isinstance(d, bool):
        return [('string', 'true'), ('int', 1), ('float', 0.0), ('list', [d])]
    if isinstance(d, str):
        wrong = [('float', 1.5), ('bool', True), ('list', ['a', 'b'])]
        return wrong if spec.coerce_str else [('int', 7), *wrong]
    common = [('string', 'abc'), ('numeric string', str(d)), ('bool', True), ('list', [d])]
    if is_int(d):
        return [
            *common,
            ('float', d + 0.5),
            ('integral float', float(d)),
            *outside(spec, integer=True),
        ]
    return [*common, ('nan', math.nan), *outside(spec, integer=False)]


def list_bad_values(spec):
    d, e = list(spec.default), element(spec)
    n = max(len(d), 1)
    out = [
        ('scalar', e),
        ('string', 'abc'),
        ('bools', [True] * n),
    ]
    if isinstance(e, str):  # a list of names: numbers, and names that cannot be the joints
        out += [('numbers', [1.0] * n), ('a name twice', [d[0]] * n), ('empty name', [''] * n)]
    else:
        out.append(('strings', [str(x) for x in d] or ['a']))
    if spec.fixed_length:
        out.append(('one more value', [*d, e]))
        if len(d) > 1:
            out.append(('one value fewer', d[:-1]))
    rest = d[1:] if d else []
    if is_float(e):
        out.append(('nan element', [math.nan, *rest]))
        out += [(f'element {label}', [x, *rest]) for label, x in outside(spec, integer=False)]
    elif is_int(e):
        # A list mixing floats and integers is no ROS parameter value: floats throughout.
        out.append(('float element', [e + 0.5, *(float(x) for x in rest)]))
        out += [(f'element {label}', [x, *rest]) for label, x in outside(spec, integer=True)]
    return out


def bad_values(spec):
    """(label, value) for every kind of value `spec` must refuse."""
    return list_bad_values(spec) if spec.is_list else scalar_bad_values(spec)


def int_candidates(spec, reference):
    """
    Return integer values inside a float spec's range, nearest `reference` first.

    `reference` is the value the node is otherwise built with; at most 3 values; for a list,
    `reference` rounded element-wise.
    """
    lo = math.ceil(spec.low) if spec.low is not None and math.isfinite(spec.low) else -(10**6)
    hi = math.floor(spec.high) if spec.high is not None and math.isfinite(spec.high) else 10**6
    if lo > hi:
        return []
    if spec.is_list:
        return [[min(max(round(x), lo), hi) for x in reference]]
    near = {round(reference), math.floor(reference), math.ceil(reference), lo, hi}
    return sorted((v for v in near if lo <= v <= hi), key=lambda v: (abs(v - reference), v))[:3]


def rcl_text(value):
    """`value` as YAML text that rcl reads as exactly that value (strings quoted)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and not math.isfinite(value):
        return '.nan' if math.isnan(value) else '.inf' if value > 0 else '-.inf'
    if isinstance(value, (int, float)):
        return repr(value)
    return '[' + ', '.join(rcl_text(v) for v in value) + ']'


def as_rcl_reads(value):
    """
    Return `value` as rcl reads its `rcl_text`.

    A subnormal (strtod's ERANGE, e.g. just below 0.0) becomes a string, alone or in a list.
    """
    if isinstance(value, list):
        return [as_rcl_reads(v) for v in value]
    if is_float(value) and 0 < abs(value) < sys.float_info.min:
        return rcl_text(value)
    return value


def alternative_text(value):
    """
    Return another spelling of a valid value that rcl reads as the same value.

    Exponent notation without a sign or a dot, hexadecimal integers, y / n / on / off.
    """
    if isinstance(value, bool):
        return 'Y' if value else 'off'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, int):
        return hex(value)
    if isinstance(value, float):
        return f'{value:e}'.replace('e+', 'e')
    return '[' + ', '.join(alternative_text(v) for v in value) + ']'


def same(a, b):
    """Equal and of the same types, NaN equal to NaN."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if type(a) is not type(b):
        return False
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


# -- building nodes --------------------------------------------------------------------------
@pytest.fixture(scope='module')
def image_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp('frames')
    assert cv2.imwrite(str(folder / 'frame0.png'), np.full((H, W), 40, np.uint8))
    return folder


@pytest.fixture(scope='module')
def context():
    """
    One rclpy Context per node class, for the whole module (get it by node name).

    Each holds a keeper node for its lifetime: rmw_fastrtps destroys the context's DDS
    participant with its last node and makes a new one with the next, and of the
    thousand or so participants the cases below would so make and destroy, one
    deadlocked inside Fast DDS now and then (destroy_participant waiting on a listener
    busy in another of its threads; seen in 2 of 6 runs of the fault suite).
    """
    made = {}

    def get(name):
        if name not in made:
            ctx = rclpy.Context()
            rclpy.init(context=ctx)
            made[name] = (ctx, rclpy.create_node(f'keeper_{name}', context=ctx))
        return made[name][0]

    yield get
    for ctx, keeper in made.values():
        keeper.destroy_node()
        ctx.try_shutdown()


@pytest.fixture
def startup_arguments():
    """set(args): the command line `check_startup_arguments` reads; cleared after."""
    yield set_startup_arguments
    set_startup_arguments([])


def base_values(name, folder):
    """Validate overrides that keep a node cheap and harmless (no port, no camera)."""
    if name == 'motor':
        return {'serial.port': '/nonexistent/risley-motor', 'autostart': False}
    if name == 'camera':
        return {**SMALL_CAMERA, 'camera.source': str(folder)}
    return dict(SMALL_CAMERA)


def build(cls, ctx, values):
    """
    Return the node, or the ParameterError message of its constructor.

    A node whose constructor raised is destroyed all the same (its rcl node, services and rosout
    publisher would otherwise stay in the context until garbage collection).
    """
    node = cls.__new__(cls)
    try:
        # Without parameter services and rosout: some thousand nodes are made here, each
        # with some 15 DDS endpoints otherwise.  Parameter handling is the same.
        node.__init__(
            context=ctx,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
            start_parameter_services=False,
            enable_rosout=False,
        )
    except ParameterError as exc:
        message = str(exc)  # (the traceback, which holds the node, goes with `exc`)
    else:
        return node
    try:
        node.destroy_node()
    except Exception:  # noqa: BLE001 - raised before the rcl node existed: nothing to free
        pass
    del node
    collect(cls)
    return message


def collect(cls):
    """
    Free the LifecycleNodes no longer used (a garbage collection, for LifecycleNode classes).

    rclpy's lifecycle state machine holds one in a reference cycle, so its rcl node (and its
    name) is freed only by the garbage collector.
    """
    if issubclass(cls, LifecycleNode):
        gc.collect()


def close(node):
    getattr(node, 'close', lambda: None)()
    node.destroy_node()


def refusal(cls, ctx, values):
    """Return the ParameterError message of constructing with `values`, None if it constructs."""
    result = build(cls, ctx, values)
    if isinstance(result, str):
        return result
    close(result)
    del result
    collect(cls)
    return None


def problems_of_refusal(spec, value, message, source=None):
    """Return what is wrong with `message` as the refusal of `value` for `spec` ([] if fine)."""
    if message is None:
        return [f'{spec.name} = {value!r} was accepted']
    wanted = [f"parameter '{spec.name}'", 'is not allowed', spec.allowed]
    if source:
        wanted.append(f'(given by {source})')
    return [
        f'{spec.name} = {value!r}: {message!r} lacks {w!r}' for w in wanted if w not in message
    ]


# -- in process: overrides ------------------------------------------------------------------
@pytest.mark.parametrize('name', list(NODES))
def test_every_bad_value_of_every_spec_is_refused_naming_parameter_and_range(
    name, context, image_folder
):
    cls, specs, _ = NODES[name]
    ctx, base = context(name), base_values(name, image_folder)
    problems, cases = [], 0
    for spec in specs:
        for label, value in bad_values(spec):
            cases += 1
            found = problems_of_refusal(spec, value, refusal(cls, ctx, {**base, spec.name: value}))
            problems += [f'[{label}] {p}' for p in found]
    assert not problems, '\n'.join(problems)
    # The failures left the context usable: a valid node still constructs in it.
    assert ctx.ok()
    assert refusal(cls, ctx, base) is None
    tally(
        'parameters_in_process', specs=len(specs), bad_values=cases, refused=cases - len(problems)
    )


@pytest.mark.parametrize('name', list(NODES))
def test_an_integer_is_taken_for_every_float_spec(name, context, image_folder):
    """
    An int inside the range constructs the node and reads back as a float.

    Where every int of the range breaks a cross-parameter check (camera.pixel_size is 0 or
    nothing), the int must be refused exactly like the same float.
    """
    cls, specs, _ = NODES[name]
    ctx, base = context(name), base_values(name, image_folder)
    accepted, like_float, no_int, problems = 0, [], [], []
    for spec in specs:
        if not is_float(element(spec)):
            continue
        candidates = int_candidates(spec, base.get(spec.name, spec.default))
        if not candidates:
            no_int.append(spec.name)
            continue
        for value in candidates:
            result = build(cls, ctx, {**base, spec.name: value})
            if isinstance(result, str):
                as_float = [float(v) for v in value] if spec.is_list else float(value)
                float_message = refusal(cls, ctx, {**base, spec.name: as_float})
                if result != float_message:
                    problems.append(
                        f'{spec.name} = {value!r}: {result} (as a float: {float_message})'
                    )
                    break
                continue
            read = result.get_parameter(spec.name)
            got = list(read.value) if spec.is_list else read.value
            close(result)
            del result
            collect(cls)
            expected = [float(v) for v in value] if spec.is_list else float(value)
            want_type = Parameter.Type.DOUBLE_ARRAY if spec.is_list else Parameter.Type.DOUBLE
            if read.type_ != want_type or not same(got, expected):
                problems.append(f'{spec.name} = {value!r} read back as {read.type_.name} {got!r}')
            accepted += 1
            break
        else:
            like_float.append(spec.name)
    assert not problems, '\n'.join(problems)
    assert accepted > 0
    tally(
        'parameters_in_process',
        accepted_int_for_float=accepted,
        int_refused_like_float=len(like_float),
        float_specs_without_int_in_range=len(no_int),
    )
    print(
        f'{name}: ints refused by a cross check exactly as floats: {like_float}; '
        f'no int in range: {no_int}'
    )


# -- in process: the text of -p NAME:=VALUE ---------------------------------------------------
@pytest.mark.parametrize('name', list(NODES))
def test_every_bad_value_written_with_p_is_refused_naming_its_source(
    name, context, image_folder, startup_arguments
):
    """
    Check that every bad value written with -p is refused, naming its source.

    The values of -p are checked as written, typed as rcl types them (rclpy may read another
    value of the same name, from a file, when the types differ).
    """
    cls, specs, node_name = NODES[name]
    ctx, base = context(name), base_values(name, image_folder)
    problems, cases = [], 0
    for spec in specs:
        for i, (label, value) in enumerate(bad_values(spec)):
            text = rcl_text(value)
            read = load_rcl_yaml(text)
            assert same(read, as_rcl_reads(value)), f'{text!r} is read as {read!r}'
            # Every other case with the node's name as prefix: -p NODE:NAME:=VALUE.
            arg = f'{node_name}:{spec.name}:={text}' if i % 2 else f'{spec.name}:={text}'
            startup_arguments([node_name, '--ros-args', '-p', arg])
            cases += 1
            found = problems_of_refusal(spec, value, refusal(cls, ctx, base), source=f'-p {arg}')
            problems += [f'[{label}] {p}' for p in found]
    # A -p for another node is not this node's.
    spec = specs[-1]
    bad = rcl_text(bad_values(spec)[0][1])
    startup_arguments([node_name, '--ros-args', '-p', f'other_node:{spec.name}:={bad}'])
    if refusal(cls, ctx, base) is not None:
        problems.append(f'-p other_node:{spec.name}:=... was taken for {node_name}')
    assert not problems, '\n'.join(problems)
    tally(
        'parameters_startup_text',
        specs=len(specs),
        bad_values=cases,
        refused=cases - len(problems),
    )


@pytest.mark.parametrize('name', list(NODES))
def test_valid_values_in_every_spelling_rcl_reads_pass_the_startup_check(
    name, context, image_folder, startup_arguments
):
    """
    Check that valid values pass the startup check in every spelling rcl reads.

    Spellings rcl reads as valid values pass: 1e-9 and 3.000000e01 are doubles to rcl, 0x550 an
    integer, Y and off booleans (PyYAML alone took the first two for strings, and the check
    refused them).
    """
    cls, specs, node_name = NODES[name]
    ctx, base = context(name), base_values(name, image_folder)
    for spell in (rcl_text, alternative_text):
        args = [node_name, '--ros-args']
        for spec in specs:
            text = spell(spec.default)
            assert same(
                load_rcl_yaml(text), list(spec.default) if spec.is_list else spec.default
            ), text
            args += ['-p', f'{spec.name}:={text}']
        startup_arguments(args)
        assert refusal(cls, ctx, base) is None, f'{spell.__name__}: {args}'
    tally('parameters_startup_text', valid_spellings_accepted=2 * len(specs))


# -- in process: cross-parameter checks -------------------------------------------------------
def test_cross_parameter_checks_refuse_naming_the_parameters(context, image_folder):
    cases = [
        (
            'motor',
            {'motor.rate': 200.0, 'motor.watchdog_timeout': 0.01},
            ["'motor.watchdog_timeout' = 0.01", '2 / motor.rate = 0.01 s'],
        ),
        ('sim', {'target.waypoints': [0.1, 0.0, 0.12]}, ["'target.waypoints'", 'even number']),
        ('sim', {'target.waypoints': []}, ["'target.waypoints'", 'even number']),
        (
            'sim',
            {'errors.sensor_to_prism': -0.05},
            ['errors.*', 'camera.sensor_to_prism', '> camera.focal_length'],
        ),
    ] + [
        (name, {'prism.plane_separation': 0.02}, ['prism.plane_separation = 0.02', 'overlap'])
        for name in ('sim', 'tracker', 'camera')
    ]
    problems = []
    for name, values, words in cases:
        cls = NODES[name][0]
        message = refusal(cls, context(name), {**base_values(name, image_folder), **values})
        if message is None or not all(w in message for w in words):
            problems.append(f'{name} {values}: {message!r}, wanted {words}')
    # Just inside the cross limits: accepted.
    for name, values in (
        ('motor', {'motor.rate': 200.0, 'motor.watchdog_timeout': 0.0101}),
        ('sim', {'target.waypoints': [0.1, 0.0]}),
    ):
        message = refusal(
            NODES[name][0], context(name), {**base_values(name, image_folder), **values}
        )
        if message is not None:
            problems.append(f'{name} {values} refused: {message}')
    assert not problems, '\n'.join(problems)
    tally('parameters_in_process', cross_checks_refused=len(cases))


# -- the installed executables -----------------------------------------------------------------
def executable(node):
    return ROOT / 'install' / f'risley_{node}' / 'lib' / f'risley_{node}' / node


def spec_of(specs, name):
    return next(s for s in specs if s.name == name)


def run_to_exit(node, *ros_args, timeout=30.0):
    """(exit status, stdout + stderr) of the executable, killed after `timeout`."""
    proc = subprocess.Popen(
        [str(executable(node)), '--ros-args', *ros_args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=os.environ.copy(),
    )
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f'{node} {ros_args} did not exit within {timeout} s:\n{out}')
    return proc.returncode, out


def start_and_interrupt(node, *ros_args, wanted, timeout=20.0):
    """
    Start the executable, wait for a line containing every string of `wanted`, then SIGINT.

    Return (exit status, output).  Killed if it does not get there.
    """
    proc = subprocess.Popen(
        [str(executable(node)), '--ros-args', *ros_args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=os.environ.copy(),
    )
    out = b''

    def started():
        return any(all(w.encode() in line for w in wanted) for line in out.splitlines())

    try:
        deadline = time.monotonic() + timeout
        while not started() and time.monotonic() < deadline:
            if select.select([proc.stdout], [], [], 0.2)[0]:
                chunk = os.read(proc.stdout.fileno(), 65536)
                if not chunk:  # exited
                    break
                out += chunk
        text = out.decode(errors='replace')
        assert started(), f'{node} {ros_args}: no line with {wanted} in {timeout} s:\n{text}'
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=15.0)
        return proc.returncode, (out + rest).decode(errors='replace')
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_executables_stop_with_one_fatal_line_for_bad_parameters(tmp_path):
    config = ['--params-file', str(CONFIG)]
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text('/**:\n  ros__parameters:\n    sim:\n      camera_rate: "abc"\n')
    malformed = tmp_path / 'malformed.yaml'
    malformed.write_text('/**:\n  ros__parameters:\n    sim: {camera_rate: [30.0\n')
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'/**:\n  ros__parameters:\n    sim:\n      camera_rate: \xff\xfe\n')
    missing = tmp_path / 'missing.yaml'
    camera_rate = spec_of(SIM_SPECS, 'sim.camera_rate')
    # (node, ros arguments, strings the one FATAL line must hold)
    cases = [
        (
            'sim_node',
            [*config, '-p', 'sim.camera_rate:=abc'],
            ["'sim.camera_rate'", camera_rate.allowed, '(given by -p sim.camera_rate:=abc)'],
        ),
        (
            'tracker_node',
            [*config, '-p', 'camera.width:=1.5'],
            [
                "'camera.width'",
                spec_of(GEOMETRY_SPECS, 'camera.width').allowed,
                '(given by -p camera.width:=1.5)',
            ],
        ),
        (
            'tracker_node',
            [*config, '-p', 'tracker.feed_forward:=maybe'],
            [
                "'tracker.feed_forward'",
                'true or false',
                '(given by -p tracker.feed_forward:=maybe)',
            ],
        ),
        (
            'motor_node',
            [
                *config,
                '-p',
                'serial.baudrate:=abc',
                '-p',
                'serial.port:=/nonexistent',
                '-p',
                'autostart:=false',
            ],
            [
                "'serial.baudrate'",
                spec_of(MOTOR_SPECS, 'serial.baudrate').allowed,
                '(given by -p serial.baudrate:=abc)',
            ],
        ),
        (
            'sim_node',
            [*config, '-p', 'motor.initial_angles_deg:=[0.0]'],
            [
                "'motor.initial_angles_deg'",
                spec_of(SIM_SPECS, 'motor.initial_angles_deg').allowed,
                '(given by -p motor.initial_angles_deg:=[0.0])',
            ],
        ),
        # A value PyYAML takes for an impossible date (rcl: a string) ended in a traceback.
        (
            'sim_node',
            [*config, '-p', 'sim.camera_rate:=2024-13-01'],
            [
                "'sim.camera_rate'",
                camera_rate.allowed,
                '(given by -p sim.camera_rate:=2024-13-01)',
            ],
        ),
        (
            'sim_node',
            [*config, '--params-file', str(overlay)],
            ["'sim.camera_rate'", camera_rate.allowed, f'(given by --params-file {overlay}'],
        ),
        (
            'sim_node',
            [*config, '--params-file', str(malformed)],
            [str(malformed), 'not valid YAML'],
        ),
        (
            'sim_node',
            [*config, '--params-file', str(binary)],
            [str(binary), 'not UTF-8'],
        ),  # was a traceback
        ('sim_node', [*config, '--params-file', str(missing)], [str(missing), 'No such file']),
    ]
    problems, fatal_exits, tracebacks = [], 0, 0
    for node, args, words in cases:
        code, out = run_to_exit(node, *args)
        fatal = [line for line in out.splitlines() if '[FATAL]' in line]
        tracebacks += 'Traceback' in out
        if code == 2 and len(fatal) == 1:
            fatal_exits += 1
        missing_words = [w for w in words if not fatal or w not in fatal[0]]
        if code != 2 or len(fatal) != 1 or missing_words or 'Traceback' in out:
            problems.append(
                f'{node} {args[2:]}: exit {code}, {len(fatal)} FATAL lines, '
                f'lacking {missing_words}:\n{out}'
            )
    record_figure(
        'parameters_executables', cases=len(cases), fatal_exits=fatal_exits, tracebacks=tracebacks
    )
    assert not problems, '\n'.join(problems)


def test_executables_start_with_an_integer_and_an_exponent_float_and_stop_on_sigint():
    config = ['--params-file', str(CONFIG)]
    runs = [
        ('sim_node', [*config, '-p', 'sim.camera_rate:=15'], ['simulating', 'at 15 Hz']),
        # 1e-9: a double to rcl, a string to PyYAML's YAML 1.1 (was refused).
        ('tracker_node', [*config, '-p', 'solver.tolerance:=1e-9'], ['tracking in']),
    ]
    stopped = tracebacks = 0
    for node, args, wanted in runs:
        code, out = start_and_interrupt(node, *args, wanted=wanted)
        assert code == 0 and 'Traceback' not in out and '[FATAL]' not in out, (
            f'{node}: exit {code}\n{out}'
        )
        stopped += 1
        tracebacks += 'Traceback' in out
    record_figure(
        'parameters_executables', started_and_stopped=stopped, start_tracebacks=tracebacks
    )


def test_the_executor_is_chosen_by_risley_executor_and_a_bad_choice_named(monkeypatch):
    """RISLEY_EXECUTOR: events (default) or single both run a node; anything else is FATAL."""
    config = ['--params-file', str(CONFIG)]
    monkeypatch.setenv('RISLEY_EXECUTOR', 'multi')
    code, out = run_to_exit('sim_node', *config)
    fatal = [line for line in out.splitlines() if '[FATAL]' in line]
    assert code == 2 and len(fatal) == 1 and 'Traceback' not in out, out
    assert "RISLEY_EXECUTOR='multi'" in fatal[0] and 'events or single' in fatal[0], fatal
    for choice in ('single', 'events'):
        monkeypatch.setenv('RISLEY_EXECUTOR', choice)
        code, out = start_and_interrupt('sim_node', *config, wanted=['simulating'])
        assert code == 0 and 'Traceback' not in out, f'{choice}: exit {code}\n{out}'
