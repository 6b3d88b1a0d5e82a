# Ground station (fpr-gcs). Every field is optional; these are the defaults.
robot_config: config/robot.yaml   # the robot: its n_legs sizes the fleet (agents 0..n-1, teleop theta^d)
bus:                         # onboard.bus.session.BusConfig, as in the agents' configs
  robot: fpr
  mode: peer
  listen: ["tcp/127.0.0.1:7447"]   # the agents' configs connect here
  connect: []
  multicast_scouting: false
  lease_ms: 1000             # a silent agent is gone (liveliness lost) after 1 s
  keep_alive: 4
  zenoh_config: null         # a zenoh JSON5 file (TLS, ACL) for the field, instead of the above
  wire: msgpack              # must match the agents (onboard.bus.codec)
# agents: [0, 1, 2]          # 0-based leg indices expected in the fleet; default: 0..n_legs-1 of the robot

teleop:                      # thesis 4.3.1: chi^d, chi_dot^d from a low-pass filter with derivative
  rate_hz: 50                # theta^d goes to each of the robot's n_legs legs
  input_timeout_s: 0.5       # no fresh input -> velocity sticks to zero (values held)
  # rate sticks: dead zone -> expo -> x max -> rate limit -> 2nd-order low-pass (cutoff, damping)
  vx:       {max: 0.5, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  vy:       {max: 0.5, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  vz:       {max: 0.3, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  yaw_rate: {max: 0.5, dead_zone: 0.05, expo: 0.3, rate_limit: 2.0, cutoff_hz: 2.0, damping: 1.0}
  # value setpoints (degrees; force in N along +z of F_Fp), set by buttons (step per press)
  roll:  {initial: 0.0,  min: -20.0, max: 20.0, step: 2.0, rate_limit: 10.0, cutoff_hz: 1.0}
  pitch: {initial: 0.0,  min: -20.0, max: 20.0, step: 2.0, rate_limit: 10.0, cutoff_hz: 1.0}
  theta: {initial: 50.0, min: 20.0,  max: 80.0, step: 2.0, rate_limit: 10.0, cutoff_hz: 1.0}
  force: {initial: 0.0,  min: 0.0,   max: 10.0, step: 0.5, rate_limit: 2.0,  cutoff_hz: 1.0}
  controller: motion         # motion | impedance
  comm_mode: auto            # auto | C | NC

gamepad:                     # SDL joystick indices (Xbox-style pad, mode 2; thesis Fig. 4.5 layout)
  joystick_index: 0
  axes:
    vx:       {index: 4, invert: true}   # right stick up = forward
    vy:       {index: 3, invert: true}   # right stick left = +y
    vz:       {index: 1, invert: true}   # left stick up = climb
    yaw_rate: {index: 0, invert: true}   # left stick left = +yaw rate
  nudges:                    # one step per press, repeated every repeat_s while held
    theta+: {buttons: [3]}   # Y
    theta-: {buttons: [0]}   # A
    roll+:  {buttons: [1]}   # B
    roll-:  {buttons: [2]}   # X
    pitch+: {buttons: [5]}   # RB
    pitch-: {buttons: [4]}   # LB
    force+: {buttons: [9]}
    force-: {buttons: [8]}
  events:                    # chords win: back+start sends kill only
    arm:      {buttons: [7]}        # start
    offboard: {buttons: [7, 5]}     # start + RB
    land:     {buttons: [6]}        # back
    disarm:   {buttons: [6, 4]}     # back + LB
    kill:     {buttons: [6, 7]}     # back + start
    toggle_controller: {buttons: [10]}
    reset_values:      {buttons: [11]}
  repeat_s: 0.25

keyboard:                    # fallback (operator UI focused); a press holds an axis for hold_s
  axes: {vx: [s, w], vy: [d, a], vz: [f, r], yaw_rate: [e, q]}
  nudges: {theta+: t, theta-: g, roll+: l, roll-: j, pitch+: i, pitch-: k, force+: y, force-: h}
  events: {arm: ctrl+a, offboard: ctrl+o, land: ctrl+l, disarm: ctrl+d, kill: ctrl+k,
           toggle_controller: ctrl+t, reset_values: ctrl+r}
  hold_s: 0.3

record: true
recorder:
  directory: logs
  prefix: fpr
  compression: zstd          # zstd | lz4 | none
  chunk_size_bytes: 1048576
  flush_interval_s: 0.5      # a kill -9 loses at most this much
  rotate_size_bytes: 536870912
  rotate_interval_s: 3600
  queue_size: 200000
  fsync: false               # true also survives power loss (slower)
  # beside the bus' JSON channels (full rate): the robot in 3D for Foxglove (/fpr/scene
  # foxglove.SceneUpdate, /tf foxglove.FrameTransforms) and the plot topics
  # (/fpr/agent/<i>/plot, /fpr/margin), drawn from robot_config above; 0: none
  scene_hz: 10.0
  gains_config: config/gains.yaml   # written as metadata (fpr.gains) and attached
  attach: []                 # more config files attached to every recording

health:
  link_timeout_s: 1.0
  battery_min_v: 10.5        # 3-cell LiPo (thesis App. B) at 3.5 V per cell
  f_max_min_n: 12.0          # N, estimated max thrust per quadrotor (C.2)
  detection_rate_min_hz: 10.0
  marker_age_max_s: 0.5
  loop_jitter_max_s: 0.005
  loop_rate_min_hz: 45.0

envelope:                    # clamp roll/pitch/leg angle where the capacity margin < threshold
  enabled: true
  threshold: 6.0             # N (margin zeta, onboard.wrench.capacity_margin); SITL: the
                              # robot.yaml FPR crashes at zeta = 3.4-4 N (tests/gcs/test_envelope_sitl.py)
  margin: zeta               # zeta | zeta_f | zeta_tau (model: robot_config above)

fleet:
  timeout_s: 2.0
  resend_s: 0.25

live:                        # live 3D view: Foxglove WebSocket (docs/foxglove.md)
  enabled: true
  host: 127.0.0.1            # loopback: this machine only (read-only, but no authentication)
  port: 8765                 # Foxglove app: Open connection -> ws://127.0.0.1:8765; 0: any free port
  scene_hz: 20.0             # 3D scene and plot topics; the bus messages go at full rate
