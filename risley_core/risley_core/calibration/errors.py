"""
The model errors of a real bench of the paper's kind after a careful but ordinary calibration.

What the experiments and `risley calibrate --sim` inject into the simulated bench
(keys and units of the sim node's `errors.*` parameters).  The pointing error they
cause is measured by `risley experiment` (README, "The experiments (Sec. 4) through
the node graph"); the paper's 4.01 px speaks of larger ones.
"""

__all__ = ['REALISTIC_ERRORS']

REALISTIC_ERRORS = {
    'errors.focal_length': 0.048e-3,  # +0.3 % of f = 16 mm (intrinsic calibration)
    'errors.principal_point': [2.0, -1.5],  # px (intrinsic calibration)
    'errors.wedge_angle_deg': 0.03,  # about 2 arcmin, within a +-3' wedge tolerance
    'errors.refractive_index': 0.001,  # glass melt tolerance
    'errors.plane_separation': 0.3e-3,  # D1 assembly
    'errors.sensor_to_prism': 0.5e-3,  # dt, camera-to-prism mounting
    'errors.target_distance': 2.0e-3,  # D2 of the manipulator's plane
    'errors.encoder_offset_deg': [0.05, -0.04],  # encoder zero of each stage
    'errors.detection_noise': 0.1,  # px per frame
}
