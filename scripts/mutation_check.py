#!/usr/bin/env python3
"""
Break the product on purpose, one way at a time, and check that the suite notices.

Each entry of MUTATIONS names a claim the suite makes, a change that removes the behaviour
behind it (exact text replacements in one file) and the tests that must then fail.  The
file is changed in place, the tests run, the file is restored (also on Ctrl-C); a file with
uncommitted changes is refused.  Prints one line per mutation: caught (the tests failed),
SURVIVED (they passed: the claim is not checked) or ERROR (pytest could not run them).

    . ./env.sh && . "$VIRTUAL_ENV/opt/ros2-tools/setup.sh"
    python scripts/mutation_check.py            # all, about 4 min on a 2-core machine
    python scripts/mutation_check.py --only feed-forward-not-clipped --list

Exit status 1 when any mutation survived or errored.  docs/results.md#mutations quotes a run.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    """One way to break the product: `edits` (old, new) in `path`; `tests` must then fail."""

    name: str
    claim: str
    path: str
    edits: tuple[tuple[str, str], ...]
    tests: tuple[str, ...]


TRACKING = 'risley_core/risley_core/control/tracking.py'
TRACKER_NODE = 'risley_tracker_node/risley_tracker_node/tracker_node.py'
LIVE = 'test/faults/test_live_parameters.py'
SHARES = 'risley_core/risley_core/studies/shares.py'

MUTATIONS = (
    Mutation(
        'feed-forward-not-clipped',
        "the tracker clips the feed-forward at the motors' speed",
        TRACKING,
        (('        if fastest > cfg.max_velocity:\n            scale',
          '        if False:\n            scale'),),
        ('test/graph/test_feed_forward_limit.py',),
    ),
    Mutation(
        'required-speed-halved',
        'the tracker reports the speed the path needs',
        TRACKING,
        (('            obs.required_velocity = fastest\n',
          '            obs.required_velocity = 0.5 * fastest\n'),),
        ('test/graph/test_feed_forward_limit.py',),
    ),
    Mutation(
        'feed-forward-halved',
        'the 50 and 200 mm/s rows through the graph',
        TRACKING,
        (('                w1 = (later.theta1 - sol.theta1) / horizon\n'
          '                w2 = (later.theta2 - sol.theta2) / horizon\n',
          '                w1 = 0.5 * (later.theta1 - sol.theta1) / horizon\n'
          '                w2 = 0.5 * (later.theta2 - sol.theta2) / horizon\n'),),
        ('test/graph/test_graph_e2e.py', '-k', '50_mm or 200_mm'),
    ),
    Mutation(
        'live-solver-not-rebuilt',
        'ros2 param set solver.* changes the solve',
        TRACKER_NODE,
        (('                self.tracker.solver = self._solver()\n', '                pass\n'),),
        (LIVE, '-k', 'tracker:solver'),
    ),
    Mutation(
        'live-tracking-law-not-reconfigured',
        'ros2 param set tracker.* changes the tracking law',
        TRACKER_NODE,
        (('            self.tracker.reconfigure(settings_from_parameters(p))\n',
          '            pass\n'),),
        (LIVE, '-k', 'tracker:tracker.command_latency or tracker:tracker.feed_forward'),
    ),
    Mutation(
        'live-sim-errors-not-rebuilt',
        'ros2 param set errors.* / sim.noise_sigma changes the simulated bench',
        'risley_sim_node/risley_sim_node/sim_node.py',
        (('                self.true = self._true_system(p)\n'
          '                self.renderer = self._renderer()\n', '                pass\n'),),
        (LIVE, '-k', 'sim:sim.noise_sigma or sim:errors.focal_length'),
    ),
    Mutation(
        'live-motor-limits-ignored',
        'ros2 param set on the motor node reaches the device',
        'risley_motor_node/risley_motor_node/motor_node.py',
        (('        v = self._values\n        self._commands.command_timeout',
          '        return\n        v = self._values\n        self._commands.command_timeout'),),
        (LIVE, '-k', 'motor:motor'),
    ),
    Mutation(
        'live-stamp-offset-ignored',
        'ros2 param set camera.stamp_offset moves the stamps',
        'risley_camera_node/risley_camera_node/camera_node.py',
        (("        self._stamp_offset = changes.get('camera.stamp_offset', self._stamp_offset)\n",
          '        pass\n'),),
        (LIVE, '-k', 'camera:camera.stamp_offset'),
    ),
    Mutation(
        'calibration-returns-nominal',
        'the calibrated static row',
        'risley_core/risley_core/calibration/fitting.py',
        (('    p = full(sol.x)\n', '    p = full(0.0 * sol.x)\n'),),
        ('test/tools/test_score.py', '-k', 'quick_experiments_rows'),
    ),
    Mutation(
        'score-rmse-doubled',
        'risley score agrees with an independent re-scoring',
        'risley_tools/risley_tools/score.py',
        (('            pointing_rmse=rmse(truth_e),\n',
          '            pointing_rmse=2.0 * rmse(truth_e),\n'),),
        ('test/tools/test_score.py', '-k', 'independent_rescoring'),
    ),
    Mutation(
        'shares-floor-without-noise',
        "a source's share is its mean square beyond the noise",
        SHARES,
        (('        floor = runs.get(NOISE, runs[LOOP])\n', '        floor = runs[LOOP]\n'),),
        ('risley_core/test/studies/test_shares.py',),
    ),
    Mutation(
        'shares-source-part-x1.5',
        'a lone source costs what its first-order propagation predicts',
        SHARES,
        (('                out[r.name] = runs[r.name] - floor\n',
          '                out[r.name] = 1.5 * (runs[r.name] - floor)\n'),),
        ('risley_core/test/studies/test_shares.py',),
    ),
    Mutation(
        'budget-noise-not-subtracted',
        'a tolerance takes the share its variance predicts',
        'risley_core/risley_core/studies/budget.py',
        (('        own = {k: (v if k == NOISE else max(v - floor, 0.0))',
          '        own = {k: v'),),
        ('risley_core/test/studies/test_budget.py', '-k', 'principal_point_tolerance'),
    ),
    Mutation(
        'recorder-drops-a-message',
        'every message rclpy received is in the bag',
        'risley_tools/risley_tools/recorder.py',
        (('            self._writer.write(self._connections[topic], stamp, data)\n'
          '            self.counts[topic] += 1\n',
          '            self.counts[topic] += 1\n'
          '            if self.counts[topic] % 100 != 50:\n'
          '                self._writer.write(self._connections[topic], stamp, data)\n'),),
        ('test/graph/test_bag_independent_reader.py', '-k', 'every_message'),
    ),
    Mutation(
        'ci-tolerates-missing-ros2-tools',
        'under CI=true the test command fails without the ros2 tools',
        'scripts/test.sh',
        (('failing the run" >&2\n    exit 1\n', 'failing the run" >&2\n'),),
        ('test/project/test_test_command.py',),
    ),
    Mutation(
        'tracker-queues-frames',
        'a tracker behind takes the newest frame and drops the rest',
        TRACKER_NODE,
        (('            if self._frame is not None:\n'
          '                self.dropped += 1  # the worker is behind: the newest frame wins\n'
          '            self._frame = (msg, self._last_frame_at, window)\n',
          '            if self._frame is not None:\n'
          '                self.dropped += 1\n'
          "            self._queue = getattr(self, '_queue', deque())\n"
          '            self._queue.append((msg, self._last_frame_at, window))\n'
          '            self._frame = self._queue[0]\n'),
         ('                frame, self._frame = self._frame, None\n',
          "                q = getattr(self, '_queue', None)\n"
          '                frame = q.popleft() if q else None\n'
          '                self._frame = q[0] if q else None\n')),
        ('test/nodes/test_nodes.py', '-k', 'newest_frame'),
    ),
    Mutation(
        'launch-drops-a-remap',
        'each launch file is its graph as described',
        'risley_bringup/risley_bringup/launch_graph.py',
        (("remappings=list(node.remaps), output='screen')",
          "remappings=list(node.remaps)[1:], output='screen')"),),
        ('test/graph/test_launch_files.py', '-k', 'launch_files_start'),
    ),
    Mutation(
        'launch-flips-an-override',
        "each launch file passes its graph's parameter values",
        'risley_bringup/risley_bringup/launch_graph.py',
        (('(device if v is EMULATOR_DEVICE else v)',
          '(device if v is EMULATOR_DEVICE else (not v if isinstance(v, bool) else v))'),),
        ('test/graph/test_launch_files.py', '-k', 'launch_files_start'),
    ),
    Mutation(
        'trace-swallows-total-reflection',
        'the scalar trace raises where the frozen reference does',
        'risley_core/risley_core/optics/trace.py',
        (('    """\n    if len(k) != 7:\n',
          '    """\n    if ops is SCALAR:\n        try:\n'
          '            return trace_components(k, c1, s1, c2, s2, ax, ay, az, mx, my, z5,'
          ' ops=None)\n'
          '        except ZeroDivisionError:\n'
          "            return (float('nan'),) * 30 + (True, False)\n"
          '    if ops is None:\n        ops = SCALAR\n    if len(k) != 7:\n'),),
        ('risley_core/test/optics/test_prism_tilt.py', '-k', 'bit_for_bit'),
    ),
    Mutation(
        'setpoints-not-led',
        "the motor node leads each setpoint by the link's request delay",
        'risley_motor_node/risley_motor_node/motor_node.py',
        (('        applied = now + self._request_delay()\n', '        applied = now\n'),),
        ('test/nodes/test_motor_node.py', '-k', 'lead_by'),
    ),
    Mutation(
        'replies-stamped-when-taken',
        'the round trips end when the replies arrived, not when a cycle takes them',
        'risley_motor_node/risley_motor_node/port_reader.py',
        (('                return chunks\n',
          '                return [(self._clock(), time.monotonic(), '
          "b''.join(c[2] for c in chunks))]\n"),),
        ('test/nodes/test_port_reader.py',),
    ),
    Mutation(
        'shaper-reference-held',
        'the setpoint shaper streams a ramp on its reference',
        'risley_core/risley_core/hardware/host.py',
        (('lambda t: [(x + v * (t - dt - h), v) for x, v in refs]', 'lambda t: refs'),),
        ('risley_core/test/hardware/test_motor_protocol.py', '-k', 'ramp_on_the_reference'),
    ),
)


def mutated(text: str, m: Mutation) -> str:
    """Return `text` with the mutation's edits; ValueError if an old text is not there once."""
    for old, new in m.edits:
        if text.count(old) != 1:
            raise ValueError(f'{m.name}: {old[:60]!r} occurs {text.count(old)} times in {m.path}')
        text = text.replace(old, new)
    return text


def run(m: Mutation, verbose: bool) -> tuple[str, float]:
    """Apply `m`, run its tests, restore the file: (verdict, seconds)."""
    path = ROOT / m.path
    if subprocess.run(['git', 'diff', '--quiet', 'HEAD', '--', m.path], cwd=ROOT).returncode:
        raise SystemExit(f'{m.path} has uncommitted changes: commit or stash them first')
    original = path.read_text()
    broken = mutated(original, m)
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'ROS_DOMAIN_ID': os.environ.get('ROS_DOMAIN_ID', str(os.getpid() % 100 + 101))}
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    start = time.monotonic()
    try:
        path.write_text(broken)
        p = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                            '-x', *m.tests], cwd=ROOT, env=env, capture_output=not verbose,
                           text=True)
    finally:
        path.write_text(original)
        signal.signal(signal.SIGTERM, previous)
    verdict = {0: 'SURVIVED', 1: 'caught'}.get(p.returncode, f'ERROR (pytest {p.returncode})')
    return verdict, time.monotonic() - start


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--only', nargs='+', metavar='NAME', help='these mutations only')
    p.add_argument('--list', action='store_true', help='list the mutations and exit')
    p.add_argument('--verbose', action='store_true', help="show pytest's output")
    args = p.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    unknown = set(args.only or ()) - {m.name for m in MUTATIONS}
    if unknown:
        p.error(f'no mutation {sorted(unknown)}; --list names them')
    if args.list:
        for m in chosen:
            print(f'{m.name:36} {m.claim}')
        return 0
    failed = 0
    for m in chosen:
        verdict, seconds = run(m, args.verbose)
        failed += verdict != 'caught'
        print(f'{verdict:10} {m.name:36} {seconds:6.1f} s  {m.claim}', flush=True)
    print(f'{len(chosen) - failed} of {len(chosen)} caught')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
