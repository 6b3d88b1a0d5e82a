# kill -9 of agent 1 in flight; its warm standby (fpr-agent --standby) takes over
# 0.2 s later as a new process (measured on the real processes: setpoints back
# after 0.13-0.20 s). Sooner than COM_OF_LOSS_T (0.3 s) and failsafe.peer_lost_s
# (0.5 s): it finds its PX4 armed in OFFBOARD, resumes at once, and the robot
# flies on (docs/failsafes.md).
name: fault-takeover-agent-C
kind: hover
controller: C
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0, end_s: 8.2, restart: true}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
