"""
Calibration of the bench from frames at known targets (`fit`).

Planned orientations, the least-squares fit with priors, identifiability (of the camera
pose and the lens too), the calibrated parameter file, intrinsics from a camera
calibration file (`camera_file`).

May import `risley_core.optics`, `.imaging`, `.control` and `.config`.
"""
