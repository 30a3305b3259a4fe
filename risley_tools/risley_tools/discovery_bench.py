"""
How fast a participant that joins a running graph hears it, per Fast DDS discovery profile.

`python -m risley_tools.discovery_bench [--joiners N] [--variants NAME ...]` (a benchmark,
not a test): for each variant of the project's transport profile (config/fastdds.xml; the
variants change only its discovery settings, `VARIANTS`) it starts the sim graph with it,
measures for `--idle` s the graph's own cost of discovery (the CPU of its processes, the bytes
on the loopback interface, which with shared memory for the data carries mostly discovery),
then starts N joiners one after another (`risley_tools.joiner echo /tracker/observation`, each
a new participant as `ros2 topic echo` is) and prints how long each took from its node's
creation to its first message.  The figures are in docs/results.md ("Joining a running graph").
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import re
import sys
import tempfile
import time

import numpy as np
from risley_tools import joiner

# Discovery settings tried: (leaseAnnouncement period [s], initialAnnouncements count,
# initialAnnouncements period [s]); None: Fast DDS's default (3 s; 5 at 0.1 s).
VARIANTS = {
    'fastdds-default': (None, None, None),
    'lease-0.2s': (0.2, None, None),  # config/fastdds.xml as shipped
    'lease-0.1s': (0.1, None, None),
    'lease-0.2s-initial-10x20ms': (0.2, 10, 0.02),
}


def _duration(seconds: float) -> str:
    whole = int(seconds)
    return f'<sec>{whole}</sec><nanosec>{round((seconds - whole) * 1e9)}</nanosec>'


def profile_text(base: str, lease: float | None, count: int | None,
                 period: float | None) -> str:
    """Return the profile `base` with its discovery settings replaced by these."""
    text = re.sub(r'\s*<leaseAnnouncement>.*?</leaseAnnouncement>', '', base, flags=re.S)
    settings = ''
    if lease is not None:
        settings += f'<leaseAnnouncement>{_duration(lease)}</leaseAnnouncement>'
    if count is not None:
        settings += (f'<initialAnnouncements><count>{count}</count>'
                     f'<period>{_duration(period)}</period></initialAnnouncements>')
    return text.replace('<discovery_config>', '<discovery_config>' + settings, 1)


def cpu_seconds(pids) -> float:
    """Return the user + system CPU seconds the processes `pids` have used."""
    tick = os.sysconf('SC_CLK_TCK')
    total = 0.0
    for pid in pids:
        try:
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


def loopback_bytes() -> int:
    """Return the bytes received on the loopback interface so far."""
    for line in Path('/proc/net/dev').read_text().splitlines():
        name, _, rest = line.partition(':')
        if name.strip() == 'lo':
            return int(rest.split()[0])
    return 0


def join_once(seconds: float = 3.0) -> dict:
    """Start one echo joiner on /tracker/observation; return its report ({} if none)."""
    return joiner.report(joiner.start('echo', '/tracker/observation', seconds), seconds) or {}


def measure(name: str, profile: Path, config: Path, out: Path, joiners: int,
            idle: float) -> dict:
    """Run the sim graph with `profile`; return its idle cost and the joiners' times."""
    from risley_tools.launcher import Graph

    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)  # the graph's and joiners'
    run = Graph('sim', [str(config)], log_dir=str(out / name / 'logs'))
    try:
        time.sleep(8.0)  # started and tracking
        if run.failed():
            raise RuntimeError(f'{run.failed()[0].name} exited; see {out / name / "logs"}')
        pids = [c.process.pid for c in run.children]
        cpu0, lo0, t0 = cpu_seconds(pids), loopback_bytes(), time.monotonic()
        time.sleep(idle)
        elapsed = time.monotonic() - t0
        cpu = (cpu_seconds(pids) - cpu0) / elapsed
        lo = (loopback_bytes() - lo0) / elapsed
        reports = [join_once() for _ in range(joiners)]
    finally:
        run.stop()
    first = [r.get('first_message_s') for r in reports]
    heard = np.array([f for f in first if f is not None])
    return {
        'variant': name, 'graph_cpu_percent': 100.0 * cpu, 'loopback_kb_per_s': lo / 1e3,
        'joiners': joiners, 'heard': int(len(heard)),
        'first_p50_s': float(np.median(heard)) if len(heard) else None,
        'first_max_s': float(heard.max()) if len(heard) else None,
        'within_0_5_s': int((heard <= 0.5).sum()),
        'first_message_s': first,
        'participant_s': [r.get('participant_s') for r in reports],
        'topic_found_s': [r.get('topic_found_s') for r in reports],
    }


def main(argv=None) -> int:
    """Measure every variant; print the table; write summary.json; return the exit status."""
    from risley_core.config import default_config_path

    parser = argparse.ArgumentParser(prog='python -m risley_tools.discovery_bench',
                                     description=__doc__)
    parser.add_argument('--config', default=None, help='parameter file (default risley.yaml)')
    parser.add_argument('--joiners', type=int, default=20, help='joiners per variant')
    parser.add_argument('--idle', type=float, default=10.0,
                        help='[s] the graph alone, for its CPU and loopback traffic')
    parser.add_argument('--variants', nargs='+', choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument('--output', default='output/bench-discovery')
    args = parser.parse_args(argv)
    config = Path(args.config) if args.config else default_config_path()
    base = (default_config_path().parent / 'fastdds.xml').read_text()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.variants:
            profile = Path(tmp) / f'{name}.xml'
            profile.write_text(profile_text(base, *VARIANTS[name]))
            print(f'{name} ...', flush=True)
            rows.append(measure(name, profile, config, out, args.joiners, args.idle))
            r = rows[-1]
            print(f'  graph CPU {r["graph_cpu_percent"]:.1f} %, loopback '
                  f'{r["loopback_kb_per_s"]:.1f} kB/s; joiners heard {r["heard"]}/{r["joiners"]}'
                  f', first message p50 {r["first_p50_s"]} s, max {r["first_max_s"]} s, '
                  f'{r["within_0_5_s"]} within 0.5 s', flush=True)
    (out / 'summary.json').write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
