# Roll / pitch / leg-angle trajectory (thesis 4.4.1 Scenario I, Fig. 4.7) with the
# decentralized C-controller, pose noise 2 cm / 2 deg. Limits: Table 4.2.
name: trajectory-C
kind: trajectory
controller: C
duration_s: 26.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
trajectory: {start_s: 6.0, period_s: 10.0, roll_amp_deg: 10.0, pitch_amp_deg: 10.0, theta_amp_deg: 8.0}
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
