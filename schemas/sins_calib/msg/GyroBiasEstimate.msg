# Running estimate of the gyro biases of a stationary strapdown unit.
#
# Body frame of the unit's case (RFU): X right, Y forward (longitudinal axis), Z up.
# The bias is the gyro error beta = measured - true angular rate, in deg/h.
# header.stamp is the time the estimate refers to (end of its averaging window);
# header.frame_id is the body frame name.

std_msgs/Header header

# Estimator: "controlled", "traditional" or "direct".
string method

# Bias estimate along body X, Y, Z [deg/h].
float64[3] bias_dph

# 1-sigma uncertainty of bias_dph along body X, Y, Z [deg/h].
float64[3] sigma_dph

# Averaging or fit window, seconds of record time (0 at the start of the first sample).
float64 window_start_s
float64 window_end_s

# Gains of the controlled loop (docs/method.md §2): K1 [1/s] velocity damping,
# K2 [1/m] (rad/s per m/s) level control, K3 [1/s] heading control. 0 where not used.
float64 k1_per_s
float64 k2_per_m
float64 k3_per_s
