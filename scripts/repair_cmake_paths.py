"""
Rewrite build-machine paths in the ROS wheels' CMake exports to this venv's.

The ros-jazzy-* wheels were built under /opt/python/cp311-cp311; their exported
CMake targets name that Python's include directory and numpy's, and CMake refuses
imported targets with non-existent include paths. Only files inside the venv change.
"""

import pathlib
import sys
import sysconfig

import numpy

BUILD_PYTHON = '/opt/python/cp311-cp311'
BUILD_NUMPY_INCLUDE = BUILD_PYTHON + '/lib/python3.11/site-packages/numpy/_core/include'
BUILD_PYTHON_INCLUDE = BUILD_PYTHON + '/include/python3.11'


def main(venv: str) -> int:
    replacements = [
        (BUILD_NUMPY_INCLUDE, numpy.get_include()),
        (BUILD_PYTHON_INCLUDE, sysconfig.get_paths()['include']),
    ]
    changed = 0
    for path in pathlib.Path(venv).rglob('*.cmake'):
        text = path.read_text(errors='surrogateescape')
        if BUILD_PYTHON not in text:
            continue
        for old, new in replacements:
            text = text.replace(old, new)
        path.write_text(text, errors='surrogateescape')
        changed += 1
    print(f'[setup] repaired {changed} CMake files')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
