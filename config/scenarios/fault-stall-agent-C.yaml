# SIGSTOP of agent 1 for 1.2 s, then SIGCONT (issue 16: 39-180 deg before). Shorter
# than failsafe.peer_lost_s (1.5 s) and COM_OF_LOSS_T (2 s): the others fly on
# in NC, agent 1 resumes, back to C (docs/failsafes.md).
name: fault-stall-agent-C
kind: hover
controller: C
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0, end_s: 9.2}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
