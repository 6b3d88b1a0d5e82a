# Hover of the 3-quadrotor FPR at theta = 45 deg, flat platform, through the
# built-in autopilots; centralized ground-truth controller (sitl/truth_controller.py).
# Limits: the thesis' real-flight decentralized C-controller results (Table 4.2).
name: hover-45
kind: hover
duration_s: 12.0
theta_deg: 45.0
climb_m: 0.6
climb_time_s: 4.0
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
  position_rmse_m: 0.10
