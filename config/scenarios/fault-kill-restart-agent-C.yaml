# kill -9 of agent 1 in flight, restarted 0.8 s later as a new process (systemd
# Restart=always in the units fpr-deploy installs). Its PX4 took the quadrotor
# into AUTO.LAND at COM_OF_LOSS_T (0.3 s) and the others followed at
# failsafe.peer_lost_s (0.5 s): the new process finds its PX4 landing and joins
# the robot's landing (docs/failsafes.md; a warm standby is back in time:
# fault-takeover-agent-C).
name: fault-kill-restart-agent-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0, end_s: 8.8, restart: true}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
