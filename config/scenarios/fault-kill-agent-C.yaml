# kill -9 of agent 1 in flight, for good (its process stops, or its whole computer:
# no zeta, no setpoint). Its PX4 takes the quadrotor into AUTO.LAND at COM_OF_LOSS_T
# (0.3 s) and holds its corner (MPC_XY_P 2, MPC_XY_VEL_P_ACC 5); the other agents see
# its zeta silent for failsafe.peer_lost_s (0.5 s) and hand theirs to AUTO.LAND too:
# the robot lands as one (docs/failsafes.md). Issue 16 measured before: tilt
# 99-180 deg, impact 3.6 m/s; the previous design (OFFBOARD descent): 48 deg.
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
