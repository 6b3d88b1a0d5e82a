# Agent 1's controller and its fallback law both raise from 8 s on (a fault of
# what they share, e.g. its estimate): no setpoint, an alert, its zeta invalid
# (the peers go NC); after failsafe.controller_fail_s (1.5 s) the robot lands as
# one while its PX4, which held the last setpoint, lands it at COM_OF_LOSS_T
# (2 s). Not survivable level on this plant (docs/failsafes.md): the limit below
# is what the issue asks, and this scenario fails it.
name: fault-controller-both-agent-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: controller, agent: 1, start_s: 8.0, fallback_too: true}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
