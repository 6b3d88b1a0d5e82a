# The whole onboard pipeline in the loop: synthetic camera frames (sitl/camera.py,
# 640x480, noise, blur, lighting, 2 % dropouts, 30 ms latency) -> ArUco detection
# -> relative-pose EKF -> state reconstruction (onboard/estimation) -> NC-controller
# (onboard/control) -> built-in autopilots -> MuJoCo plant. Hover at theta = 45 deg.
#
# beta = 0: with robot.yaml's beta = 45 deg the yaw rule (3.37) turns the cameras
# of Table D.1 (estimation CameraConfig default) so that the marker projects at
# v ~ 500 px, just below the 480 px image; with beta = 0 it is near the centre.
# (Reported to the coordinator: beta or the camera extrinsics need checking.)
name: vision-hover-NC
kind: hover
controller: NC
sensing: vision
yaw_constant_deg: 0.0
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
criteria:
  after_s: 6.0
  roll_rmse_deg: 5.0
  pitch_rmse_deg: 4.2
  mean_theta_rmse_deg: 3.8
