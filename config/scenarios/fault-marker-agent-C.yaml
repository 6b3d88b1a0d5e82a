# Agent 1's camera loses the marker for 6 s (issue 16: that agent alone descended
# and disarmed, legs 61 deg apart, tilt 22 deg). After failsafe.descent_after_s
# (3 s) it lands and says so in its zeta: the robot lands as one.
name: fault-marker-agent-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: marker, agent: 1, start_s: 8.0, end_s: 14.0}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
