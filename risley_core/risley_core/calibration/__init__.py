"""
Calibration of the bench from frames at known targets (`fit`).

Planned orientations, the least-squares fit with priors, identifiability (of the camera
pose and the lens too), the calibrated parameter file, intrinsics from a camera
calibration file (`camera_file`); the error budget of a bench (`budget`: Monte Carlo over
tolerances, static test) and the shares of one bench's errors (`shares`: static and dynamic
tests through the in-process loop).

May import `risley_core.optics`, `.imaging`, `.control`, `.config` and `.simulation`.
"""
