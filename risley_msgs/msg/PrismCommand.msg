# Setpoint for the two rotation stages of a Risley prism pair.
#
# Angles are the paper's rotation angles theta_r1, theta_r2 about Z_P of the prism
# frame O_P (see risley_core/optics/geometry.py). They are continuous (unwrapped):
# a command of 7.0 rad means one full turn past 0.717 rad, never a jump at +-pi.
# The stamp is the time at which the setpoint is meant to be reached.

std_msgs/Header header

float64 prism1_angle      # theta_r1 [rad], continuous
float64 prism2_angle      # theta_r2 [rad], continuous
float64 prism1_velocity   # feed-forward omega_r1 [rad/s]
float64 prism2_velocity   # feed-forward omega_r2 [rad/s]
