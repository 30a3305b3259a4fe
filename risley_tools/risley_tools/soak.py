"""
`risley soak`: a graph for minutes on a moving target, with participants joining and leaving.

A benchmark, not a test: it prints what it measured and judges nothing.  It runs the `sim`
graph (or `--graph sim-motor`: the motor node and its emulator drive the stages) on the sim's
looping 50 mm/s path (config/sim.yaml) and listens from a process of its own.  With
`--joiners`, every minute a recorder and an echo join the running graph for 5 s each
(`python -m risley_tools.joiner`: new participants, as `ros2 bag record` and `ros2 topic echo`
started beside it are) and report how long their first message took.  Per minute it prints:
the joint states' rate and the longest gap between their stamps, the frames the camera
produced (/sim/target, one per frame) and the share the tracker processed
(/tracker/observation), the stops on the command timeout (the `command_timeouts` the stages'
node reports on /diagnostics), the resident memory of every node, each joiner's first message,
and the WARN and ERROR lines the nodes logged, and what the machine did to all of them: the
longest its own loop overslept (every process paused: a VM snapshot) and the hypervisor's
steal time.  `summary.json` in `--output` holds it all.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import re
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
from risley_tools import joiner
from risley_tools.arguments import number
from risley_tools.background import BackgroundNode
from risley_tools.load import steal_fraction, steal_seconds

HELP = ('run a graph for minutes on a moving target; print per minute its rates, gaps, '
        'stops, memory and joiners')
DESCRIPTION = __doc__
JOINER_SECONDS = 5.0
# The joiners listen to these: the tracker's output and the stages' state.
JOINER_TOPICS = {'echo': '/tracker/observation', 'record': '/prisms/joint_states'}
STAGE_NODES = {'sim': 'sim', 'sim-motor': 'motor'}  # the node whose stages time out
_LEVEL = re.compile(r'^\[(WARN|ERROR|FATAL)\]')


class Monitor(BackgroundNode):
    """What the soak counts, received in its own process (own context, own thread)."""

    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import QoSProfile
        from risley_msgs.msg import TrackerObservation
        from risley_ros.topics import stamp_seconds
        from sensor_msgs.msg import JointState

        super().__init__('risley_soak')
        self._lock = threading.Lock()
        self.joint_stamps: list[float] = []
        self.frame_stamps: list[float] = []
        self.observation_stamps: list[float] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        q = QoSProfile(depth=500)

        def keep(into):
            def take(msg):
                with self._lock:
                    into.append(stamp_seconds(msg.header.stamp))
            return take

        def diagnostics(msg):
            with self._lock:
                for status in msg.status:
                    self.diagnostics[status.name] = {v.key: v.value for v in status.values}

        self.node.create_subscription(JointState, '/prisms/joint_states',
                                      keep(self.joint_stamps), q)
        self.node.create_subscription(PointStamped, '/sim/target', keep(self.frame_stamps), q)
        self.node.create_subscription(TrackerObservation, '/tracker/observation',
                                      keep(self.observation_stamps), q)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics, q)
        self.start()

    def now(self) -> float:
        """Return the ROS time [s] the nodes stamp with."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def take(self) -> dict:
        """Return and clear what came since the last call."""
        with self._lock:
            taken = {
                'joints': np.array(self.joint_stamps),
                'frames': np.array(self.frame_stamps),
                'observations': np.array(self.observation_stamps),
                'diagnostics': {k: dict(v) for k, v in self.diagnostics.items()},
            }
            self.joint_stamps.clear()
            self.frame_stamps.clear()
            self.observation_stamps.clear()
        return taken


def rss_mb(pid: int) -> float | None:
    """Return the resident memory [MB] of process `pid`, or None once it is gone."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def gap_figures(stamps: np.ndarray, before: float | None) -> tuple[float, float]:
    """Return (rate [1/s], longest gap [s]) of sorted stamps; `before`: the previous one."""
    if before is not None:
        stamps = np.concatenate(([before], stamps))
    if len(stamps) < 2:
        return 0.0, float('nan')
    span = float(stamps[-1] - stamps[0])
    return (len(stamps) - 1) / span if span > 0 else 0.0, float(np.diff(stamps).max())


def processed_fraction(frames: np.ndarray, observations: set) -> float:
    """Return the share of frame stamps the tracker observed (nan without frames)."""
    if len(frames) == 0:
        return float('nan')
    return sum(1 for t in frames if round(t * 1e9) in observations) / len(frames)


def start_joiners(out: Path, minute: int) -> list[subprocess.Popen]:
    """Start the minute's joiners (an echo and a recorder) as processes of their own."""
    return [joiner.start(kind, topic, JOINER_SECONDS,
                         out / f'joiner-bag-{minute:03d}' if kind == 'record' else None)
            for kind, topic in JOINER_TOPICS.items()]


def joiner_results(procs: list[subprocess.Popen]) -> list[dict]:
    """Return the reports of finished joiners (`risley_tools.joiner`'s JSON lines)."""
    reports = [joiner.report(proc, JOINER_SECONDS) for proc in procs]
    return [r for r in reports if r is not None]


def row_text(row: dict) -> str:
    """Return one minute's figures as a line."""
    joiners = ' '.join(
        f'{k} {"-" if v is None else f"{v:.2f}s"}' for k, v in row['joiners'].items())
    rss = ' '.join(f'{k} {v:.0f}' for k, v in row['rss_mb'].items() if v is not None)
    return (
        f'{row["minute"]:>4} {row["joint_states_per_s"]:>7.1f} '
        f'{row["joint_state_gap_max_s"] * 1e3:>7.1f} {row["frames"]:>6} '
        f'{100 * row["processed_fraction"]:>8.2f}% {row["command_timeout_stops"]:>5} '
        f'{row["warn_lines"]:>4}/{row["error_lines"]:<4}'
        + (f'  the soak itself paused {row["soak_paused_s"]:.2f} s'
           if row.get('soak_paused_s', 0.0) > 0.1 else '')
        + (f'  steal {100 * row["steal_fraction"]:.0f} %'
           if row.get('steal_fraction', 0.0) >= 0.01 else '')
        + f'  rss [MB] {rss}'
        + (f'  joiners {joiners}' if row['joiners'] else '')
    )


HEADER = (f'{"min":>4} {"js/s":>7} {"gap ms":>7} {"frames":>6} {"processed":>9} '
          f'{"stops":>5} {"warn/err":>9}')


def soak(config: Path, out: Path, minutes: float, graph: str, joiners: bool,
         camera_rate: float, echo: bool = False, report=print) -> list[dict]:
    """Run the soak; call `report` with each line; return the per-minute rows."""
    from risley_tools.experiment import write_parameters
    from risley_tools.launcher import Graph

    out.mkdir(parents=True, exist_ok=True)
    overlay = out / 'params.yaml'
    write_parameters(overlay, {'sim.camera_rate': float(camera_rate)})
    monitor = Monitor()
    rows: list[dict] = []
    run = Graph(graph, [str(config), str(overlay)], echo=echo, log_dir=str(out / 'logs'))
    try:
        deadline = time.monotonic() + 30.0
        while not monitor.frame_stamps and time.monotonic() < deadline:
            if run.failed():
                raise RuntimeError(f'{run.failed()[0].name} exited; see {out / "logs"}')
            time.sleep(0.05)
        if not monitor.frame_stamps:
            raise RuntimeError(f'no frame within 30 s; see {out / "logs"}')
        monitor.take()  # the minutes count from the first frame
        report(HEADER)
        line_index = {c.name: len(c.lines) for c in run.children}
        stops_before = None
        last_joint = None
        observed: set[int] = set()
        pending_frames = np.array([])
        start = time.monotonic()
        minute = 0
        while time.monotonic() - start < minutes * 60.0 - 1e-6:
            minute += 1
            minute_end = start + min(minute * 60.0, minutes * 60.0)
            procs = start_joiners(out, minute) if joiners else []
            # The soak's own 0.2 s loop: a long wake-up means this process did not run either
            # (a machine paused: a VM snapshot, swapping), not something of the graph alone.
            began, pause, stolen = time.monotonic(), 0.0, steal_seconds()
            woke = began
            while time.monotonic() < minute_end:
                if run.failed():
                    raise RuntimeError(f'{run.failed()[0].name} exited; see {out / "logs"}')
                time.sleep(0.2)
                pause, woke = max(pause, time.monotonic() - woke - 0.2), time.monotonic()
            joined = joiner_results(procs) if procs else []
            shutil.rmtree(out / f'joiner-bag-{minute:03d}', ignore_errors=True)  # only timed
            got = monitor.take()
            rate, gap = gap_figures(np.sort(got['joints']), last_joint)
            if len(got['joints']):
                last_joint = float(got['joints'].max())
            observed |= {round(t * 1e9) for t in got['observations']}
            # A frame's observation may come in the next minute: frames are scored a minute
            # late, against what has come by then.
            frames = np.concatenate((pending_frames, got['frames']))
            recent = frames > (monitor.now() - 2.0)
            scored, pending_frames = frames[~recent], frames[recent]
            stage = got['diagnostics'].get(STAGE_NODES[graph], {})
            stops = int(stage.get('command_timeouts', 0) or 0)
            warn = err = 0
            for child in run.children:
                lines = child.lines[line_index[child.name]:]
                line_index[child.name] += len(lines)
                for text in lines:
                    level = _LEVEL.match(text)
                    if level:
                        warn += level.group(1) == 'WARN'
                        err += level.group(1) != 'WARN'
            row = {
                'minute': minute,
                'joint_states_per_s': rate,
                'joint_state_gap_max_s': gap,
                'frames': int(len(got['frames'])),
                'frames_scored': int(len(scored)),
                'processed_fraction': processed_fraction(scored, observed),
                'command_timeout_stops': stops - (stops_before if stops_before is not None
                                                  else 0),
                'warn_lines': warn,
                'error_lines': err,
                'rss_mb': {c.name: rss_mb(c.process.pid) for c in run.children},
                'soak_paused_s': pause,  # the longest its loop overslept
                # CPU the hypervisor gave other machines, per core of this one (a VM's
                # neighbours): a graph starved by it is not starved by itself.
                'steal_fraction': steal_fraction(began, stolen),
                'joiners': {r['kind']: r['first_message_s'] for r in joined},
                'joiner_participants_s': {r['kind']: r['participant_s'] for r in joined},
            }
            stops_before = stops
            rows.append(row)
            report(row_text(row))
    finally:
        run.stop()
        monitor.close()
    (out / 'summary.json').write_text(json.dumps(rows, indent=1))
    return rows


def add_arguments(p) -> None:
    """Add the flags of `risley soak` to the parser `p`."""
    p.add_argument('--config', default=None, help='parameter file (default config/risley.yaml)')
    p.add_argument('--minutes', type=number(0.05, 24 * 60, 'min'), default=5.0,
                   help='how long (default 5)')
    p.add_argument('--graph', choices=tuple(STAGE_NODES), default='sim',
                   help='sim (simulated stages) or sim-motor (motor node, emulator)')
    p.add_argument('--joiners', action='store_true',
                   help='every minute an echo and a recorder join for 5 s')
    p.add_argument('--camera-rate', type=number(1.0, 1000.0, 'Hz'), default=30.0,
                   help='sim.camera_rate [Hz] (default 30)')
    p.add_argument('--output', default='output/soak', help='output folder')
    p.add_argument('--verbose', action='store_true', help="show the nodes' output")


def main(args) -> int:
    """Run `risley soak`; return the exit status."""
    from risley_core.config import default_config_path

    config = Path(args.config) if args.config else default_config_path()
    print(f'risley soak: the {args.graph} graph for {args.minutes:g} min at '
          f'{args.camera_rate:g} Hz' + (', joiners every minute' if args.joiners else '')
          + f'; output in {args.output}', flush=True)
    soak(config, Path(args.output), args.minutes, args.graph, args.joiners, args.camera_rate,
         echo=args.verbose, report=lambda line: print(line, flush=True))
    return 0


if __name__ == '__main__':
    parser = argparse.ArgumentParser(prog='risley soak', description=__doc__)
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
