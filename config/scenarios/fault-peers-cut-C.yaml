# No zeta between any two agents from 8 s on (a dead agent-to-agent network):
# NC at once (4.3.2), and beyond failsafe.peer_lost_s the agents land the robot
# in NC (the thesis' emergency case, 4.4: "still capable of maintaining their own
# control and landing properly").
name: fault-peers-cut-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: peers, start_s: 8.0}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
