# Ground station of `fpr-sitl demo` (gcs.config.GcsConfig): config/gcs.yaml with the
# leg-angle reference starting where the agents start (theta0_deg = 45) and longer
# ack timeouts (the demo runs n + 2 processes on a 2-core machine). The demo writes the
# effective copy (robot_config = --robot, ports, recorder directory) into
# out/demo-*/config/gcs.yaml; the fleet (agents 0..n-1) follows the robot's n_legs.
robot_config: config/robot.yaml  # replaced by the demo's --robot
bus:
  robot: fpr
  mode: peer
  listen: ["tcp/127.0.0.1:7447"]   # the agents' configs connect here
  connect: []
  multicast_scouting: false
  lease_ms: 1000
teleop:
  rate_hz: 50
  input_timeout_s: 0.5
  vx:       {max: 0.5, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  vy:       {max: 0.5, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  vz:       {max: 0.3, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  yaw_rate: {max: 0.5, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  roll:  {initial: 0.0,  min: -20.0, max: 20.0, step: 2.0, rate_limit: 10.0, cutoff_hz: 1.0}
  pitch: {initial: 0.0,  min: -20.0, max: 20.0, step: 2.0, rate_limit: 10.0, cutoff_hz: 1.0}
  theta: {initial: 45.0, min: 20.0,  max: 80.0, step: 2.0, rate_limit: 10.0, cutoff_hz: 1.0}
  force: {initial: 0.0,  min: 0.0,   max: 10.0, step: 0.5, rate_limit: 2.0,  cutoff_hz: 1.0}
  controller: motion
  comm_mode: auto
record: true
recorder:
  directory: logs              # replaced by out/demo-*/ by the demo
  prefix: fpr-demo
  compression: zstd
  flush_interval_s: 0.5
  scene_hz: 10.0               # the 3D channels of the recording (0: none)
envelope:
  enabled: true
  threshold: 6.0               # N, see config/gcs.yaml
  margin: zeta
fleet:
  timeout_s: 5.0
  resend_s: 0.25
live:                          # the live 3D view while the demo flies: Foxglove app ->
  enabled: true                # Open connection -> ws://127.0.0.1:8765 (docs/foxglove.md)
  host: 127.0.0.1
  port: 8765
  scene_hz: 20.0
