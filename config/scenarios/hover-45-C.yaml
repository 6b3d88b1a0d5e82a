# Hover at theta = 45 deg with the decentralized C-controller (onboard/control,
# config/gains.yaml: Table 4.1), pose noise of thesis 4.4.1 (2 cm / 2 deg),
# through the built-in autopilots. Limits: thesis Table 4.2 real-flight results.
name: hover-45-C
kind: hover
controller: C
duration_s: 14.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
pose_noise_m: 0.02
pose_noise_deg: 2.0
control_rate_hz: 20.0
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
