# A 2 s marker occlusion for all agents during a C-controller hover: no relative
# pose is measured; every agent predicts with its own attitude (EKF prediction)
# and holds the rest; no crash, and the Table 4.2 limits still hold.
name: occlusion-2s-C
kind: hover
controller: C
duration_s: 16.0
climb_m: 0.75
climb_time_s: 3.0
occlusion: {start_s: 8.0, end_s: 10.0}
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
