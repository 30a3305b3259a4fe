"""
Calibration of the bench from frames at known targets (`fit`).

Planned orientations, the least-squares fit with priors, identifiability, the
calibrated parameter file.

May import `risley_core.optics`, `.imaging`, `.control` and `.config`.
"""
