# What the tracker saw in one camera frame and what it did about it.
# The stamp is the exposure time of the frame the observation comes from.

uint8 STATUS_OK = 0            # target reachable, command issued
uint8 STATUS_BLIND_ZONE = 1    # target inside the central blind zone (region R2)
uint8 STATUS_OUT_OF_RANGE = 2  # target beyond the outer edge of the annulus
uint8 STATUS_LOST = 3          # no marker detected; holding or searching
uint8 STATUS_SEARCHING = 4     # search pattern running

std_msgs/Header header

bool detected                  # marker found in this frame
float64 u                      # marker centroid, column [px]
float64 v                      # marker centroid, row [px]
float64 error_u                # u - c_x [px]
float64 error_v                # v - c_y [px]
float64 error                  # sqrt(error_u^2 + error_v^2) [px]

geometry_msgs/Point target_point   # located target M5 in the prism frame O_P [m]
float64 target_distance            # D2 the target was located at [m]: target.distance, or the
                                   # ranging estimate in use with tracker.ranging
float64 target_distance_estimate   # tracker.ranging: the running estimate of D2 [m]; NaN without
float64 target_distance_sigma      # tracker.ranging: its standard deviation [m]; NaN without
uint8 status                       # one of STATUS_*
string status_text                 # human-readable reason

float64 prism1_angle           # prism angles at exposure time [rad]
float64 prism2_angle
float64 command_prism1_angle   # commanded angles [rad], continuous
float64 command_prism2_angle

uint32 solver_iterations       # iterations of the inverse solver
float64 solver_residual        # boresight miss distance at the target plane [m]
float64 latency                # exposure time to command publication [s]
