# Agent 1's controller raises from 8 s on (issue 16: it sent no setpoint, its PX4
# landed it alone, silently). Now it alerts, flies its fallback law (a second,
# independent instance of the controller in NC, on the reference numpy model),
# marks its zeta invalid (the peers go NC), and after failsafe.controller_fail_s
# (1.5 s) the robot lands as one (docs/failsafes.md).
name: fault-controller-agent-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: controller, agent: 1, start_s: 8.0}
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
