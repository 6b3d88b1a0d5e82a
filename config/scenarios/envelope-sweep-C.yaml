# Envelope protection in flight (issue 8 item 2, paper sec. 5.1): the operator
# asks for the legs at 5 deg (zeta < 0 there: the paper's simulations crashed
# when the margin reached zero). The ground station's shaping (gcs.teleop,
# thesis 4.3.1) sweeps theta at 4 deg/s and its envelope (gcs.envelope on
# onboard.wrench's zeta) stops the command where zeta = 6 N (theta ~ 20 deg);
# the C-controller holds. Without the envelope the same sweep loses control
# (tests/gcs/test_envelope_sitl.py flies both; 6 N is justified there).
# Sensing: ground truth + 4.4.1 noise (cameras off).
name: envelope-sweep-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
ground_station:
  teleop:
    theta: {initial: 45.0, min: 5.0, max: 85.0, step: 1.0, rate_limit: 4.0, cutoff_hz: 1.0}
  envelope_threshold_n: 6.0
  script:
    - {t: 4.0, set: {theta: 5.0}}
criteria:
  after_s: 4.0
  margin_min_n: 5.95
  saturated_fraction_max: 0.05
  height_min_m: 1.2
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8   # Table 4.2 limits
