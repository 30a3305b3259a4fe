# risley: the simulated bench, the sim node's own keys (the sim graphs load this file
# before config/risley.yaml, which holds the bench's geometry and stage limits).  Its
# model errors make the simulated bench differ from the one the tracker assumes.
# A parameter file given after it overrides its keys in a `/**/sim:` or `/**:` section.
# SI units; angles in degrees only under keys ending in _deg.
/**/sim:
  ros__parameters:
    sim:
      camera_rate: 30.0              # [Hz]
      motor_rate: 200.0              # [Hz] motor simulation and joint states
      simulate_motors: true          # false: the motor node drives the stages
      publish_clock: false           # true: run on simulated time (/clock)
      time_scale: 1.0                # simulated s per wall s with publish_clock
      noise_sigma: 2.0               # [DN]
      seed: 0
      start_delay: 0.0               # [s] before the target starts moving
      exposure_delay: 0.0            # [s] with the motor node: exposure ends this long before
      joint_state_wait: 0.05         # [s] longest wait for the motor node's joint states
      exposure_time: 0.0             # [s] motion blur over the exposure (0: instantaneous)
      stamp_at: middle               # image stamp at the exposure's start, middle or end
    marker:
      diameter: 0.02                 # [m]
    # How the target moves on the plane at target.distance (prism frame, metres).
    target:
      mode: waypoints                # static | waypoints | circle | figure_eight
      waypoints: [0.08, -0.05, 0.11, 0.0, 0.08, 0.05]   # x1, y1, x2, y2, ...
      speed: 0.05                    # [m/s]
      acceleration: 0.0              # [m/s^2] of waypoint moves; 0: instant corners
      dwell: 2.0                     # [s] at each point in static mode
      center: [0.1, 0.0]             # [m] circle and figure_eight
      radius: 0.03                   # [m]
      loop: true
    # The simulated stages (their limits: config/risley.yaml).
    motor:
      encoder_counts: 65536          # per turn
      initial_angles_deg: [0.0, 0.0] # where they power on (the sim-motor graph's emulator too)
    # Model errors of the simulated bench, unknown to the tracker.
    errors:
      focal_length: 0.0              # [m]
      principal_point: [0.0, 0.0]    # [px]
      wedge_angle_deg: 0.0
      refractive_index: 0.0
      plane_separation: 0.0          # [m]
      sensor_to_prism: 0.0           # [m]
      target_distance: 0.0           # [m]
      camera_rotation_deg: [0.0, 0.0, 0.0]   # camera pose (camera.pose_rotation_deg)
      camera_offset: [0.0, 0.0]      # [m] (camera.pose_offset)
      encoder_offset_deg: [0.0, 0.0]
      distortion: [0.0, 0.0, 0.0, 0.0, 0.0]  # D, of camera.distortion_model (none: plumb_bob)
      encoder_periodic_deg: [0.0, 0.0]        # once-per-turn encoder error, amplitude
      encoder_periodic_phase_deg: [0.0, 0.0]  # its phase
      backlash_deg: [0.0, 0.0]       # gear play between motor (encoder) and prism
      detection_noise: 0.0           # [px]
