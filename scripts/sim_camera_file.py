#!/usr/bin/env python3
"""
Write the camera file that camera_calibration would give for the simulated bench.

    . ./env.sh && python scripts/sim_camera_file.py [--errors bench] [--config FILE] OUT.yaml

The bench is the config's camera with an error set of the experiments (`ERROR_SETS`); the
file (ROS ost.yaml) holds its true f and principal point and the design's lens, the set's
`errors.distortion` being the residual the calibration leaves unknown
(`camera_file.lens_calibration_of`).  For the bench rows of the experiment table (docs/results.md):
`risley calibrate --sim --errors bench --camera-file OUT.yaml`.
"""

import argparse
import sys


def main() -> int:
    """Write the file; return the exit status."""
    from risley_core.calibration.camera_file import lens_calibration_of, write_ros_camera_file
    from risley_core.config import ConfigError, load_config
    from risley_core.optics import perturbed_from_parameters
    from risley_core.studies import ERROR_SETS

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('output', help='the camera file to write (ROS ost.yaml)')
    parser.add_argument('--errors', choices=sorted(ERROR_SETS), default='bench')
    parser.add_argument('--config', default=None,
                        help='parameter file (default config/risley.yaml)')
    args = parser.parse_args()
    try:
        nominal, _ = load_config(args.config)
    except ConfigError as exc:
        print(f'sim_camera_file: {exc}', file=sys.stderr)
        return 2
    true = perturbed_from_parameters(nominal, ERROR_SETS[args.errors]).camera
    path = write_ros_camera_file(lens_calibration_of(true, nominal.camera), args.output, 'bench')
    print(f'{path}: f {true.fx:.6g} px, principal point ({true.principal_point[0]:.6g}, '
          f'{true.principal_point[1]:.6g}) px, the lens residual of {args.errors!r} left out')
    return 0


if __name__ == '__main__':
    sys.exit(main())
