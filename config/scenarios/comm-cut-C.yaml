# Hover with the C-controller; the peer links are cut hard for 0.4 s, shorter
# than failsafe.peer_lost_s (0.5 s): every agent falls back to the NC scheme
# (4.3.2) and returns to C after; the robot flies on. (A longer cut lands the
# robot, by AUTO.LAND: fault-peers-cut-C; with failsafe.landing "offboard" and
# peer_lost_s 1.5 s, cuts up to 1.5 s are flown through in NC.)
name: comm-cut-C
kind: hover
controller: C
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
comm_cut: {start_s: 7.0, end_s: 7.4}
criteria:
  after_s: 6.0
  roll_rmse_deg: 5.0
  pitch_rmse_deg: 4.2
  mean_theta_rmse_deg: 3.8
