# The ground station dies at 8 s (issue 16: the robot held 25-30 s, sank 0.3 m and
# never landed). After failsafe.gcs_lost_s (5 s) without teleop the agents land
# the robot together and say so in their telemetry.
name: fault-gcs-lost-C
kind: hover
controller: C
duration_s: 24.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: gcs, start_s: 8.0}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
