"""
Parameters: node specs, parameter files and the system built from a file.

The specs every node declares (`specs`), parameter files read as rcl reads them
(`rcl_yaml`), and the system built from a file (`files`).

May import `risley_core.optics` (to build the `System`).
"""
