# Tolerances of a bench for `risley budget` (1 sigma, normal), under the simulator's
# errors.* names (see config/risley.yaml, sim node).  The sizes of the experiments'
# realistic errors (risley_core/studies/error_sets.py) plus the camera's pose and the
# prisms' tilts.
tolerances:
  errors.focal_length: 0.048e-3          # [m], 0.3 % of f (intrinsic calibration)
  errors.principal_point: [2.0, 1.5]     # [px] (intrinsic calibration)
  errors.wedge_angle_deg: 0.03           # about 2 arcmin
  errors.refractive_index: 0.001         # glass melt
  errors.plane_separation: 0.3e-3        # [m] D1, assembly
  errors.sensor_to_prism: 0.5e-3         # [m] dt, camera mount
  errors.target_distance: 2.0e-3         # [m] D2
  errors.camera_rotation_deg: [0.1, 0.1, 0.1]   # camera tilt against the prism axis, roll
  errors.camera_offset: [0.5e-3, 0.5e-3]  # [m] optical centre off the prism axis
  errors.distortion: [0.004, 0.002, 1.0e-4, 1.0e-4, 0.0]  # residual of the lens calibration
  errors.encoder_offset_deg: [0.05, 0.05]  # encoder zeros
  # Prism tilts (x1, y1, x2, y2), estimates, not measured: a rotation stage bolted to the
  # bench without adjustment (its bearing's own wobble is smaller, tens of urad) and a
  # prism seated in its cell, about 1 arcmin each.
  errors.axis_tilt_deg: [0.02, 0.02, 0.02, 0.02]   # rotation axes against Z_P
  errors.face_tilt_deg: [0.02, 0.02, 0.02, 0.02]   # plane faces against their axes
  errors.detection_noise: 0.1            # [px] per detection (not drawn)
  # The drive trains (the budget's static test and calibration move through them).
  errors.encoder_periodic_deg: [0.01, 0.01]  # once-per-turn error (code disc eccentricity)
  errors.backlash_deg: [0.01, 0.01]          # gear play of each stage
