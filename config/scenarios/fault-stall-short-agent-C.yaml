# SIGSTOP of agent 1 for 0.2 s, then SIGCONT: shorter than COM_OF_LOSS_T (0.3 s)
# and failsafe.peer_lost_s (0.5 s): its PX4 holds the last setpoint, the others
# fly on in NC, agent 1 resumes, back to C (docs/failsafes.md).
name: fault-stall-short-agent-C
kind: hover
controller: C
duration_s: 16.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0, end_s: 8.2}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
