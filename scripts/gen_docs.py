#!/usr/bin/env python3
"""
Write the generated reference blocks of docs/: node topics and parameters, command options.

    . ./env.sh && python scripts/gen_docs.py            # rewrite the blocks in docs/
    . ./env.sh && python scripts/gen_docs.py --check    # exit 1 naming the pages not current

A page holds hand-written text and generated blocks, each between
`<!-- BEGIN GENERATED <kind> <name> -->` and `<!-- END GENERATED -->`:

* `parameters <node>` (and `parameters geometry`): every ParamSpec the node declares
  (risley_core/risley_core/config/specs.py and the node's SPECS) with its type, default,
  unit, range and whether `ros2 param set` may change it while the node runs;
* `topics <node>` and `topics all`: the node's endpoints as declared in ENDPOINTS below
  (topic, type, direction, QoS, condition); test/project/test_docs.py checks the declaration
  against the endpoints each node creates, so a node and its page cannot part;
* `options risley <subcommand>`, `options motor_emulator` and `options firmware_qemu`: the
  flags of the argument parsers.

test/project/test_docs.py regenerates every page and fails when the bytes differ.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import importlib
import math
import os
from pathlib import Path
import re
import sys

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
BLOCK = re.compile(
    r'(<!-- BEGIN GENERATED (?P<key>[^>]+?) -->\n)(?P<body>.*?)(<!-- END GENERATED -->)', re.S
)
NOTE = '<!-- written by scripts/gen_docs.py: edit the specs or ENDPOINTS, then run it -->\n'

# Node name -> (module, its spec tuple, whether it declares the geometry keys too).
NODES = {
    'sim': ('risley_sim_node.parameters', 'SPECS', True),
    'tracker': ('risley_tracker_node.parameters', 'SPECS', True),
    'motor': ('risley_motor_node.parameters', 'SPECS', False),
    'camera': ('risley_camera_node.camera_node', 'CAMERA_SPECS', True),
    'prism_controller': ('risley_sim_node.controller_standin', 'SPECS', False),
}


@dataclass(frozen=True)
class Endpoint:
    """
    One publisher ('out') or subscription ('in') a node creates.

    `topic` as the node names it: relative names move with the node's namespace.  `when`
    maps a parameter to the values under which the endpoint exists (none: always).
    """

    node: str
    direction: str
    topic: str
    type: str
    reliability: str  # 'reliable' or 'best effort'
    depth: int  # keep last
    what: str
    when: tuple[tuple[str, tuple], ...] = ()
    durability: str = 'volatile'

    @property
    def qos(self) -> str:
        return f'{self.reliability}, {self.durability}, keep last {self.depth}'

    def exists(self, values: dict) -> bool:
        """Return whether the node creates this endpoint with these parameter values."""
        return all(values[name] in allowed for name, allowed in self.when)


IMAGE, INFO = 'sensor_msgs/msg/Image', 'sensor_msgs/msg/CameraInfo'
JOINTS, COMMAND = 'sensor_msgs/msg/JointState', 'risley_msgs/msg/PrismCommand'
DIAGNOSTICS = ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
SIMULATED, DRIVEN = (('sim.simulate_motors', (True,)),), (('sim.simulate_motors', (False,)),)
ENDPOINTS = (
    Endpoint('sim', 'out', 'camera/image_raw', IMAGE, 'reliable', 2,
             'the rendered frame, mono8; stamp: the exposure (`sim.stamp_at`)'),
    Endpoint('sim', 'out', 'camera/camera_info', INFO, 'reliable', 100,
             'the nominal camera, as a calibrated camera driver would publish it'),
    Endpoint('sim', 'out', 'sim/target', 'geometry_msgs/msg/PointStamped', 'reliable', 100,
             'the true target in the prism frame [m], one per frame with its stamp'),
    Endpoint('sim', 'out', 'sim/prism_angles', JOINTS, 'reliable', 100,
             "the true prism angles [rad] at each frame's stamp (with encoder errors or "
             'backlash the joint states are not the truth)'),
    Endpoint('sim', 'out', 'prisms/joint_states', JOINTS, 'reliable', 200,
             'the simulated encoders, joints `prism1`, `prism2` [rad, rad/s], at '
             '`sim.motor_rate`', SIMULATED),
    Endpoint('sim', 'in', 'prisms/command', COMMAND, 'best effort', 1,
             'the setpoints, taken as the motor node takes them', SIMULATED),
    Endpoint('sim', 'in', 'prisms/joint_states', JOINTS, 'best effort', 200,
             "the motor node's encoder readings, to render at", DRIVEN),
    Endpoint('sim', 'out', '/clock', 'rosgraph_msgs/msg/Clock', 'reliable', 10,
             'simulated time', (('sim.publish_clock', (True,)),)),
    Endpoint('sim', 'out', *DIAGNOSTICS, 'reliable', 10, 'status and counters'),
    Endpoint('tracker', 'in', 'camera/image_raw', IMAGE, 'reliable', 2,
             'the frames (a worker takes the newest, older ones are dropped)'),
    Endpoint('tracker', 'in', 'camera/camera_info', INFO, 'reliable', 1,
             'checked against or taken for the configured camera (`tracker.camera_info`)',
             (('tracker.camera_info', ('check', 'use')),)),
    Endpoint('tracker', 'in', 'prisms/joint_states', JOINTS, 'best effort', 200,
             "the prism angles, interpolated at each frame's exposure"),
    Endpoint('tracker', 'out', 'prisms/command', COMMAND, 'reliable', 1,
             'one setpoint per processed frame',
             (('tracker.command_output', ('prism_command',)),)),
    Endpoint('tracker', 'out', 'prism_controller/joint_trajectory',
             'trajectory_msgs/msg/JointTrajectory', 'reliable', 1,
             'one two-point trajectory per processed frame, for joint_trajectory_controller '
             '(remap to its `~/joint_trajectory`)',
             (('tracker.command_output', ('joint_trajectory',)),)),
    Endpoint('tracker', 'out', 'prism_controller/commands', 'std_msgs/msg/Float64MultiArray',
             'reliable', 1,
             'angles or velocities per processed frame, for a forward_command_controller (remap '
             'to its `~/commands`)',
             (('tracker.command_output', ('forward_position', 'forward_velocity')),)),
    Endpoint('tracker', 'out', 'tracker/observation', 'risley_msgs/msg/TrackerObservation',
             'reliable', 100, 'what it saw in each frame and what it did'),
    Endpoint('tracker', 'out', 'tracker/debug_image', IMAGE, 'reliable', 1,
             'the processed frame annotated, bgr8, at most `tracker.debug_image_rate` and '
             'only while subscribed; created when `tracker.debug_image` is set (at start or '
             'later)', (('tracker.debug_image', (True,)),)),
    Endpoint('tracker', 'out', *DIAGNOSTICS, 'reliable', 10, 'status and counters'),
    Endpoint('motor', 'out', 'prisms/joint_states', JOINTS, 'reliable', 200,
             'the encoders, joints `prism1`, `prism2` [rad, rad/s], at `motor.rate`, while '
             'active (a lifecycle publisher)'),
    Endpoint('motor', 'in', 'prisms/command', COMMAND, 'best effort', 1,
             'the setpoints'),
    Endpoint('motor', 'out', *DIAGNOSTICS, 'reliable', 10, 'status and counters'),
    Endpoint('prism_controller', 'in', '~/joint_trajectory',
             'trajectory_msgs/msg/JointTrajectory', 'reliable', 10,
             "joint_trajectory_controller's input", (('controller.type', ('joint_trajectory',)),)),
    Endpoint('prism_controller', 'in', '~/commands', 'std_msgs/msg/Float64MultiArray',
             'reliable', 10, "forward_command_controller's input",
             (('controller.type', ('forward_position', 'forward_velocity')),)),
    Endpoint('prism_controller', 'out', '/joint_states', JOINTS, 'reliable', 100,
             "joint_state_broadcaster's: every joint, `controller.extra_joints` first, prism 2 "
             'before prism 1, at `controller.rate`'),
    Endpoint('prism_controller', 'out', *DIAGNOSTICS, 'reliable', 10, 'status and counters'),
    Endpoint('camera', 'out', 'camera/image_raw', IMAGE, 'reliable', 10,
             'the frames, `camera.encoding`, `camera.roi` / `camera.binning` in size; stamp: the '
             "grab time (GenICam: the exposure's middle by the device's clock) plus "
             '`camera.stamp_offset`'),
    Endpoint('camera', 'out', 'camera/camera_info', INFO, 'reliable', 10,
             'the configured camera, with the same header; `roi` and `binning_x/y` the window'),
    Endpoint('camera', 'out', *DIAGNOSTICS, 'reliable', 10, 'status and counters'),
)
# Every node also has rclpy's own /parameter_events and /rosout (and a lifecycle node its
# ~/transition_event); they are left out of the tables.
STANDARD_TOPICS = ('/parameter_events', '/rosout')


def _cell(text: str) -> str:
    """Return `text` for a table cell: pipes escaped, `<` and `>` too outside code spans."""
    parts = text.replace('|', '\\|').replace('\n', ' ').split('`')
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace('<', '&lt;').replace('>', '&gt;')
    return '`'.join(parts)


def _ros_type(spec) -> str:
    scalar = spec._element
    kind = (
        'bool' if isinstance(scalar, bool)
        else 'string' if isinstance(scalar, str)
        else 'integer' if isinstance(scalar, int)
        else 'double'
    )
    if not spec.is_list:
        return kind
    return f'{kind}[{len(spec.default)}]' if spec.fixed_length else f'{kind}[]'


def _value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_value(v) for v in value) + ']'
    return str(value)


def _bound(x, integer: bool) -> str:
    if x is None or (isinstance(x, float) and math.isinf(x)):
        return '-inf' if x is not None and x < 0 else 'inf'
    return f'{int(x)}' if integer else f'{x:g}'


def _range(spec) -> str:
    if spec.choices is not None:
        return ', '.join(f'`{c}`' for c in spec.choices)
    scalar = spec._element
    if isinstance(scalar, (bool, str)):
        return '-'
    integer = isinstance(scalar, int)
    low = '-inf' if spec.low is None else _bound(spec.low, integer)
    high = 'inf' if spec.high is None else _bound(spec.high, integer)
    return f'[{low}, {high}]'


def specs_of(node: str) -> tuple:
    """Return the node's own specs (without the geometry ones), in declaration order."""
    module, name, _ = NODES[node]
    return tuple(getattr(importlib.import_module(module), name))


def geometry_specs() -> tuple:
    from risley_core.config import GEOMETRY_SPECS

    return tuple(GEOMETRY_SPECS)


def parameter_table(specs) -> str:
    rows = [
        '| parameter | type | default | unit | range | set while running | description |',
        '|---|---|---|---|---|---|---|',
    ]
    for s in specs:
        rows.append(
            f'| `{s.name}` | {_ros_type(s)} | `{_value(s.default)}` | {s.unit or "-"} | '
            f'{_range(s)} | {"no" if s.read_only else "yes"} | {_cell(s.description)} |'
        )
    return '\n'.join(rows) + '\n'


def parameters(name: str) -> str:
    if name == 'geometry':
        return parameter_table(geometry_specs())
    if name not in NODES:
        raise KeyError(f'no node {name!r} (nodes: {", ".join(NODES)})')
    text = parameter_table(specs_of(name))
    if NODES[name][2]:
        text += ('\nand the geometry parameters, [nodes/index.md](index.md#geometry), all read-'
                 'only.\n')
    return text


def _when(endpoint: Endpoint) -> str:
    if not endpoint.when:
        return 'always'
    return ', '.join(
        f'`{name}` ' + ' or '.join(f'`{_value(v)}`' for v in allowed)
        for name, allowed in endpoint.when
    )


def topics(name: str) -> str:
    if name == 'all':
        return topics_overview()
    if name not in NODES:
        raise KeyError(f'no node {name!r} (nodes: {", ".join(NODES)})')
    rows = [
        '| | topic | type | QoS | when | what |',
        '|---|---|---|---|---|---|',
    ]
    for e in (e for e in ENDPOINTS if e.node == name):
        rows.append(
            f'| {"publishes" if e.direction == "out" else "subscribes"} | `{e.topic}` | '
            f'`{e.type}` | {e.qos} | {_when(e)} | {_cell(e.what)} |'
        )
    return '\n'.join(rows) + '\n'


def topics_overview() -> str:
    order: list[str] = []
    for e in ENDPOINTS:
        if e.topic not in order:
            order.append(e.topic)
    rows = ['| topic | type | published by | subscribed by |', '|---|---|---|---|']
    for topic in order:
        ends = [e for e in ENDPOINTS if e.topic == topic]
        types = sorted({e.type for e in ends})

        def who(direction: str, ends=ends) -> str:
            return ', '.join(
                f'[{e.node}]({e.node}.md)'
                + ('' if not e.when else f' ({_when(e)})')
                for e in ends if e.direction == direction
            ) or '-'

        rows.append(
            f'| `{topic}` | ' + ', '.join(f'`{t}`' for t in types)
            + f' | {who("out")} | {who("in")} |'
        )
    return '\n'.join(rows) + '\n'


def _parser(name: str) -> argparse.ArgumentParser:
    if name == 'motor_emulator':
        from risley_motor_node.emulator import build_parser as emulator_parser

        return emulator_parser()
    if name == 'firmware_qemu':
        from risley_motor_node.firmware_qemu import build_parser as firmware_parser

        return firmware_parser()
    from risley_core.apps.cli import build_parser

    return build_parser()


def risley_subcommands() -> dict[str, argparse.ArgumentParser]:
    """Return {name: parser} of every `risley` subcommand, the plugins' included."""
    parser = _parser('risley')
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _argument(action: argparse.Action) -> str:
    if action.nargs == 0:
        return '-'
    metavar = action.metavar or (action.dest.upper() if action.option_strings else action.dest)
    names = list(metavar) if isinstance(metavar, tuple) else [metavar]
    if action.choices is not None and action.metavar is None:
        names = ['{' + ','.join(str(c) for c in action.choices) + '}']
    text = ' '.join(names)
    if action.nargs in ('+', '*'):
        text += ' ...'
    return f'`{text}`'


def _generic(text: str) -> str:
    """Write a name made from this process's id (`/tmp/risley-motor-1234`) as `...-<pid>`."""
    return re.sub(rf'-{os.getpid()}\b', '-<pid>', text)


def _help(action: argparse.Action) -> str:
    text = action.help or ''
    if '%(' in text:
        text = text % {**vars(action), 'prog': ''}
    # A default computed from this process (the emulator's link) is written generically.
    return _cell(_generic(text))


def option_table(parser: argparse.ArgumentParser) -> str:
    rows = ['| option | argument | default | |', '|---|---|---|---|']
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        name = ', '.join(f'`{o}`' for o in a.option_strings) or f'{a.dest} (positional)'
        default = a.default
        if isinstance(default, str):
            default = _generic(default)
        unset = default is None or default is False or default == [] or (
            default is argparse.SUPPRESS
        )
        shown = '-' if unset or a.nargs == 0 else (
            f'`{_value(list(default) if isinstance(default, tuple) else default)}`'
        )
        rows.append(f'| {name} | {_argument(a)} | {shown} | {_help(a)} |')
    return '\n'.join(rows) + '\n'


def options(name: str) -> str:
    words = name.split()
    if words in (['motor_emulator'], ['firmware_qemu']):
        return option_table(_parser(words[0]))
    if len(words) == 2 and words[0] == 'risley':
        commands = risley_subcommands()
        if words[1] not in commands:
            raise KeyError(f'no subcommand risley {words[1]}')
        return option_table(commands[words[1]])
    raise KeyError(f'no parser {name!r}')


KINDS = {'parameters': parameters, 'topics': topics, 'options': options}


def block(key: str) -> str:
    kind, _, name = key.partition(' ')
    if kind not in KINDS:
        raise KeyError(f'unknown block kind {kind!r} in "{key}" (kinds: {", ".join(KINDS)})')
    return NOTE + KINDS[kind](name)


def render(text: str) -> str:
    """Return `text` with every generated block written afresh."""
    return BLOCK.sub(lambda m: m.group(1) + block(m.group('key')) + m.group(4), text)


def pages() -> list[Path]:
    return sorted(DOCS.rglob('*.md'))


def keys_in(paths) -> set[str]:
    return {m.group('key') for path in paths for m in BLOCK.finditer(path.read_text())}


def required_keys() -> set[str]:
    """Return the blocks the docs must hold: every node, every subcommand, the emulators."""
    return (
        {f'parameters {n}' for n in (*NODES, 'geometry')}
        | {f'topics {n}' for n in (*NODES, 'all')}
        | {f'options risley {c}' for c in risley_subcommands()}
        | {'options motor_emulator', 'options firmware_qemu'}
    )


def stale_pages() -> list[str]:
    """Return the problems: pages whose generated blocks are not current, blocks missing."""
    problems = [
        f'{path.relative_to(ROOT)} is not current'
        for path in pages()
        if render(path.read_text()) != path.read_text()
    ]
    missing = sorted(required_keys() - keys_in(pages()))
    problems += [f'no page holds the block "{key}": add it to one' for key in missing]
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--check', action='store_true',
                        help='change nothing; exit 1 when a page is not current')
    args = parser.parse_args(argv)
    if args.check:
        problems = stale_pages()
        for problem in problems:
            print(f'gen_docs: {problem}', file=sys.stderr)
        if problems:
            print('gen_docs: run `python scripts/gen_docs.py`', file=sys.stderr)
        return 1 if problems else 0
    for path in pages():
        text = path.read_text()
        new = render(text)
        if new != text:
            path.write_text(new)
            print(f'wrote {path.relative_to(ROOT)}')
    missing = sorted(required_keys() - keys_in(pages()))
    for key in missing:
        print(f'gen_docs: no page holds the block "{key}"', file=sys.stderr)
    return 1 if missing else 0


if __name__ == '__main__':
    sys.exit(main())
