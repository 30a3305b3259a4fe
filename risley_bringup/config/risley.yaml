# risley: the paper's bench (Li et al., Opt. Express 2020, Sec. 2.1 and 4) and the
# settings of the nodes that run on it.  A ROS 2 parameter file, one section per node
# (`/**/tracker`: the node named tracker in any namespace), so a node gets only the keys
# it declares; what several nodes share is under `/**/*` (every node).  The simulated
# bench's own keys are in config/sim.yaml, which the sim graphs load as well.
# `/**/*` and not `/**`: rcl applies a node's sections in the order their names first
# appear, and `-p NAME:=VALUE` writes to `/**`; a `/**` here would come before the node
# sections, and every -p (and every later file's `/**:`) would lose to them.
# SI units: lengths in metres, times in seconds; angles in degrees only under keys
# ending in _deg.  `ros2 param describe <node> <key>` gives each key's allowed range.
/**/*:
  ros__parameters:
    # ---- geometry: the tracker, the sim, the camera node and the `risley` command ----
    prism:
      refractive_index: 1.517        # n (K9 / N-BK7-like glass)
      wedge_angle_deg: 10.0          # alpha
      thin_end_thickness: 0.005      # d0 [m]
      clear_aperture: 0.080          # Dp [m], diameter
      plane_separation: 0.067        # D1 [m], surface 1 to surface 4
      # tilts (zero: the paper's pair), prisms 1 and 2 as [x1, y1, x2, y2]: each rotation
      # axis tilted about X_P, Y_P (whole prism, about its plane face's centre), and each
      # plane face tilted about the prism's own x (thin end), y axes (turns with it)
      axis_tilt_deg: [0.0, 0.0, 0.0, 0.0]
      face_tilt_deg: [0.0, 0.0, 0.0, 0.0]
    camera:
      focal_length: 0.016            # f [m]
      # 1360 x 1024 px of 6.45 um: the 6.605 mm sensor height gives the paper's
      # field angle theta_c = 2 atan(3.3024 / 16) = 23.32 deg at f = 16 mm.
      pixel_size: 6.45e-6            # [m]
      width: 1360                    # [px]
      height: 1024                   # [px]
      principal_point: [679.5, 511.5]  # (c_x, c_y) [px], the sensor centre
      sensor_to_prism: 0.060         # dt [m], image sensor to surface 1
      # pose against the prism pair (zero: the paper's): turned about X_P, Y_P, Z_P,
      # optical centre moved across Z_P
      pose_rotation_deg: [0.0, 0.0, 0.0]
      pose_offset: [0.0, 0.0]        # [m]
      # Lens distortion, OpenCV's / CameraInfo's: none | plumb_bob (D = k1, k2, p1, p2, k3)
      # | rational_polynomial (k1, k2, p1, p2, k3, k4, k5, k6), of normalized coordinates.
      distortion_model: none
      distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
    target:
      distance: 1.0                  # D2 [m], surface 4 to the target plane
    # ---- the stages: the motor node drives them, the sim simulates them, the tracker
    # plans within their limits
    motor:
      max_velocity_deg: 150.0        # [deg/s], the paper's motors (Sec. 4)
      max_acceleration_deg: 3000.0   # [deg/s^2]
      command_timeout: 0.25          # [s] stages decelerate to rest without fresh commands (sim, motor node)
# ---- tracker node --------------------------------------------------------------------
/**/tracker:
  ros__parameters:
    tracker:
      mode: continuous               # continuous (dynamic test) | one_shot (static test)
      method: exact                  # exact | irm | two-step | first-order
      estimator: kalman              # kalman (position, velocity, acceleration) | line_fit
      camera_info: check             # camera/camera_info: check (warn if it differs) | use | ignore
      estimator_noise_px: 0.2        # kalman: noise of a located point [px]
      jerk_density: 2.0              # kalman: white-noise jerk [m^2/s^5]
      estimator_gate: 5.0            # kalman: [sigma] miss that restarts the motion estimate
      velocity_window: 0.2           # line_fit [s]
      maneuver_threshold: 0.0005     # line_fit [m]
      feed_forward: true             # command the target predicted for when it takes effect
      command_latency: 0.005         # [s] command published -> effect at the motors
      max_prediction: 0.25           # [s] a frame processed later sends no new command
      new_target_px: 3.0             # one_shot: marker moved at rest = new target [px]
      settle_velocity_deg: 0.5       # one_shot [deg/s]
      settle_time: 0.2               # one_shot [s]
      lost_hold_time: 0.1            # [s] hold where the marker was, then search
      search_time: 5.0               # [s] of searching for a lost marker
      search_dwell_frames: 2         # frames at rest at each look of the search
      search_margin_px: 48.0         # [px] >= the marker's radius in the image
      ranging: false                 # estimate D2 from the prisms' baseline (target.distance = prior)
      debug_image: false             # publish tracker/debug_image: the frame annotated, bgr8
      debug_image_rate: 5.0          # [Hz] at most, with debug_image
    solver:                          # also the `risley` command's (solve, locate)
      tolerance: 1.0e-7              # boresight miss allowed on the target plane [m]
      max_iterations: 50
    detector:
      min_area: 30.0                 # [px]
      max_area: 60000.0              # [px]
      min_contrast: 60.0             # [DN]
      min_fill_ratio: 0.6
      roi_half_size: 160             # [px]
    motor:
      encoder_offset_deg: [0.0, 0.0] # true angle = encoder + offset; from `risley calibrate`
# ---- camera node: what to read and how to publish it ----------------------------------
/**/camera:
  ros__parameters:
    camera:
      source: "0"                    # V4L2 device number or path, video file, image folder
      rate: 30.0                     # [Hz] for video files and folders
      loop: false
      encoding: mono8
      frame_id: camera
      stamp_offset: 0.0              # [s] added to the grab time: -(exposure/2 + readout)
# ---- motor node: the stage controller over serial --------------------------------------
/**/motor:
  ros__parameters:
    motor:
      rate: 200.0                    # [Hz] control cycle and joint states
      watchdog_timeout: 0.2          # [s] device stops the stages without setpoints
      reconnect_period: 1.0          # [s] between attempts to reopen a lost port
    serial:
      port: /dev/ttyUSB0             # the stage controller
      device_id: ""                  # required IDENTITY device_id ("": any, then always the same unit)
      baudrate: 1000000
      timeout: 0.05                  # [s] for a STATUS reply
      max_missing_replies: 20
      measure_request_delay: false   # true: lead setpoints by half the round trip (docs/nodes/motor.md)
      request_delay: 0.0             # [s] else the delay the setpoints lead by, as told
