# SIGSTOP of agent 1 for 1.2 s, then SIGCONT (issue 16: 39-180 deg before). Longer
# than COM_OF_LOSS_T (0.3 s): its PX4 holds its corner in AUTO.LAND; the others
# see its zeta silent for failsafe.peer_lost_s (0.5 s) and hand theirs to AUTO.LAND
# too; agent 1 resumes into the landing (docs/failsafes.md).
name: fault-stall-agent-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0, end_s: 9.2}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
