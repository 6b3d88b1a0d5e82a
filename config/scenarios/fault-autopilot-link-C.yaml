# Agent 1's MAVLink link to its PX4 is cut for 1.5 s, then the operator lands
# (issue 16: that agent stayed "armed" while its PX4 stayed OFFBOARD; land sent
# one quadrotor to AUTO.LAND alone; 37 deg, tipped).
name: fault-autopilot-link-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
land_at_s: 10.0
faults:
  - {kind: autopilot_link, agent: 1, start_s: 8.0, end_s: 9.5}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
