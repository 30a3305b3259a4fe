# risley: parameters of the paper's bench (Li et al., Opt. Express 2020, Sec. 2.1, 4).
# A ROS 2 parameter file: every node and the `risley` command read it.
# SI units: lengths in metres; angles in degrees only under keys ending in _deg.
/**:
  ros__parameters:
    prism:
      refractive_index: 1.517        # n (K9 / N-BK7-like glass)
      wedge_angle_deg: 10.0          # alpha
      thin_end_thickness: 0.005      # d0 [m]
      clear_aperture: 0.080          # Dp [m], diameter
      plane_separation: 0.067        # D1 [m], surface 1 to surface 4
    camera:
      focal_length: 0.016            # f [m]
      # 1360 x 1024 px of 6.45 um: the 6.605 mm sensor height gives the paper's
      # field angle theta_c = 2 atan(3.3024 / 16) = 23.32 deg at f = 16 mm.
      pixel_size: 6.45e-6            # [m]
      width: 1360                    # [px]
      height: 1024                   # [px]
      principal_point: [679.5, 511.5]  # (c_x, c_y) [px], the sensor centre
      sensor_to_prism: 0.060         # dt [m], image sensor to surface 1
    target:
      distance: 1.0                  # D2 [m], surface 4 to the target plane
    solver:
      tolerance: 1.0e-7              # boresight miss allowed on the target plane [m]
      max_iterations: 50
