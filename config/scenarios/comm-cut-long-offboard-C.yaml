# The thesis' communication cut (4.3.2) of 1.2 s, flown through in NC, with the
# agents' failsafe of a PX4 without a horizontal position: failsafe.landing
# "offboard", peer_lost_s 1.5 s, COM_OF_LOSS_T 2 s (docs/failsafes.md; with the
# default "autopilot" design a cut longer than peer_lost_s, 0.5 s, lands the
# robot: fault-peers-cut-C).
name: comm-cut-long-offboard-C
kind: hover
controller: C
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
comm_cut: {start_s: 7.0, end_s: 8.2}
agent: {failsafe: {landing: offboard, peer_lost_s: 1.5}}
offboard_loss_timeout_s: 2.0
criteria:
  after_s: 6.0
  roll_rmse_deg: 5.0
  pitch_rmse_deg: 4.2
  mean_theta_rmse_deg: 3.8
