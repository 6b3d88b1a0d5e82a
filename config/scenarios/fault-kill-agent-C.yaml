# kill -9 of agent 1 in flight (its process stops: no zeta, no setpoint). The
# other agents see its zeta silent for failsafe.peer_lost_s (1.5 s) and land the
# robot as one, in NC, at the autopilots' MPC_LAND_SPEED; agent 1's own PX4 takes
# over after COM_OF_LOSS_T (2 s) and lands its quadrotor at that same speed
# (docs/failsafes.md). Issue 16 measured before: tilt 99-180 deg, impact 3.6 m/s.
name: fault-kill-agent-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
