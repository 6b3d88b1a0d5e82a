# kill -9 of agent 1 in flight, restarted 0.8 s later as a new process (systemd
# Restart=always in the units fpr-deploy installs): it finds its PX4 armed in
# OFFBOARD, takes over at once (its PX4 held the last setpoint, COM_OF_LOSS_T
# 2 s), and the robot flies on (docs/failsafes.md).
name: fault-kill-restart-agent-C
kind: hover
controller: C
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0, end_s: 8.8, restart: true}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
