# The whole onboard pipeline in the loop: synthetic camera frames (sitl/camera.py,
# 640x480, noise, blur, lighting, 2 % dropouts, 30 ms latency) -> ArUco detection
# -> relative-pose EKF -> state reconstruction (onboard/estimation) -> NC-controller
# (onboard/control) -> built-in autopilots -> MuJoCo plant. Hover at theta = 45 deg.
#
# robot.yaml's beta = 45 deg with the yaw rule (3.37): Table D.1's camera angles,
# composed about static axes (onboard.estimation.config.FixedTransform), point
# each camera at the marker (about 6 deg off-axis at theta = 45 deg).
name: vision-hover-NC
kind: hover
controller: NC
sensing: vision
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
criteria:
  after_s: 6.0
  roll_rmse_deg: 5.0
  pitch_rmse_deg: 4.2
  mean_theta_rmse_deg: 3.8
