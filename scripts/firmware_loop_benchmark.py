#!/usr/bin/env python3
"""
Print how the firmware in the loop tracks against the emulator, over many pairs of runs.

    . ./env.sh && python scripts/firmware_loop_benchmark.py --pairs 30 [--load 0]

Runs test/graph/test_firmware_graph.py (the sim-motor graph with the Python emulator, then the
sim-firmware graph with the firmware's ARM image in QEMU, on the same path, every frame scored
from the truth) `--pairs` times and reads each run's figures from output/faults/figures.json.
One pair cannot resolve a difference of a few tenths of a pixel (one run's RMSE scatters with
the frames' timing at the corners), so this prints the mean difference of the RMSEs with its
standard error and a 95 % interval (t distribution), and both graphs' figures.  A benchmark,
not a test: its figures are what docs/results.md reports.  `--load N` runs N busy processes
beside it.  Needs the firmware tools (scripts/firmware_tools.sh) and a built tree.
"""

import argparse
import sys

from pairs import BUSY_SECONDS, graph_env, mean_interval, parse_args, run_test, summary
from risley_tools.load import busy_processes

TEST = 'test/graph/test_firmware_graph.py'
EMULATOR = 'e2e_sim_motor_emulator_50mm_15hz'
FIRMWARE = 'e2e_sim_firmware_qemu_50mm_15hz'


def one_pair(env: dict) -> dict | None:
    """Run the test once; return its two graphs' figures, None if it wrote none."""
    figures, passed, tail = run_test([TEST], env)
    if EMULATOR not in figures or FIRMWARE not in figures:
        print(tail, file=sys.stderr)
        return None
    return {'emulator': figures[EMULATOR], 'firmware': figures[FIRMWARE], 'passed': passed}


def main() -> int:
    args = parse_args(argparse.ArgumentParser(description=__doc__.split('\n\n')[0]), 30)
    env = graph_env()
    pairs = []
    with busy_processes(args.load, max_seconds=BUSY_SECONDS):
        for k in range(args.pairs):
            pair = one_pair(env)
            if pair is None:
                print(f'pair {k + 1}: no figures (the test failed before scoring)')
                continue
            pairs.append(pair)
            e, f = pair['emulator'], pair['firmware']
            print(f"pair {k + 1}: RMSE emulator {e['rmse_px']:.2f} firmware {f['rmse_px']:.2f}"
                  f" px, frames {e['frames']}/{f['frames']}, test "
                  + ('passed' if pair['passed'] else 'FAILED'), flush=True)
    if len(pairs) < 2:
        print('fewer than 2 pairs scored')
        return 1
    diff = [p['firmware']['rmse_px'] - p['emulator']['rmse_px'] for p in pairs]
    n = len(diff)
    mean, se, low, high = mean_interval(diff)
    print(f'\n{n} pairs of {args.pairs} scored, {sum(p["passed"] for p in pairs)} tests passed, '
          f'load {args.load}')
    for name in ('emulator', 'firmware'):
        for key in ('rmse_px', 'steady_p95_px', 'median_px', 'frames'):
            print(f'{name:9s} {key:14s} ' + summary([float(p[name][key]) for p in pairs]))
    print(f'firmware minus emulator RMSE: mean {mean:.3f} px, standard error {se:.3f}, '
          f'95 % interval {low:.3f} .. {high:.3f} px')
    return 0


if __name__ == '__main__':
    sys.exit(main())
