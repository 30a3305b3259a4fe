#!/usr/bin/env python3
"""
Print how each ros2_control output tracks against the tracker's own PrismCommand, over pairs.

    . ./env.sh && python scripts/ros2_control_benchmark.py --pairs 10 [--outputs ...] [--load 0]

Runs test/graph/test_graph_e2e.py's ros2_control test (the sim-ros2-control graph on the
paper's 50 mm/s path: a prism_command baseline through the controller stand-in, then the
output, each scored from the truth) `--pairs` times per output, and reads each run's figures
from output/faults/figures.json.  Prints, per output, the ratio of its RMSE to its baseline's
with the mean's standard error and 95 % interval (Student's t): the output is within 10 % of
the PrismCommand path when the interval's top is under 1.10.  A benchmark, not a test: its
figures are what docs/actuators/ros2_control.md reports.  `--load N` runs N busy processes
beside it.  Needs a built tree.
"""

import argparse
import sys

from pairs import BUSY_SECONDS, graph_env, mean_interval, parse_args, run_test, summary
from risley_tools.load import busy_processes

TEST = 'test/graph/test_graph_e2e.py::test_ros2_control_outputs_drive_the_simulated_stages'
OUTPUTS = ('joint_trajectory', 'forward_velocity', 'forward_position')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--outputs', nargs='+', choices=OUTPUTS, default=list(OUTPUTS))
    args = parse_args(ap, 10, ' per output')
    env = graph_env()
    runs: dict[str, list[dict]] = {o: [] for o in args.outputs}
    with busy_processes(args.load, max_seconds=BUSY_SECONDS):
        for k in range(args.pairs):  # outputs interleaved: the machine's hours fall on each
            for output in args.outputs:
                figures, passed, tail = run_test([f'{TEST}[{output}]'], env)
                row = figures.get(f'e2e_ros2_control_{output}')
                if row is None:
                    print(f'pair {k + 1} {output}: no figures (the test failed before scoring)\n'
                          + tail, file=sys.stderr)
                    continue
                runs[output].append({**row, 'passed': passed})
                print(f"pair {k + 1} {output}: RMSE {row['rmse_px']:.3f} px, prism_command "
                      f"{row['prism_command_rmse_px']:.3f}, ratio "
                      f"{row['ratio_to_prism_command']:.3f}, frames {row['frames']}, test "
                      + ('passed' if passed else 'FAILED'), flush=True)
    status = 0
    print(f'\nload {args.load}')
    for output, rows in runs.items():
        if len(rows) < 2:
            print(f'{output}: fewer than 2 pairs scored')
            status = 1
            continue
        ratios = [r['ratio_to_prism_command'] for r in rows]
        mean, se, low, high = mean_interval(ratios)
        print(f'{output}: {len(rows)} pairs of {args.pairs}, {sum(r["passed"] for r in rows)} '
              f'tests passed')
        print(f'  RMSE [px]               {summary([r["rmse_px"] for r in rows])}')
        print(f'  prism_command RMSE [px] {summary([r["prism_command_rmse_px"] for r in rows])}')
        print(f'  ratio to prism_command: mean {mean:.3f}, standard error {se:.3f}, '
              f'95 % interval {low:.3f} .. {high:.3f}: '
              + ('within 10 %' if high < 1.10 else 'within 10 % not shown'))
    return status


if __name__ == '__main__':
    sys.exit(main())
