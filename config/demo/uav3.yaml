# Demo agent 3 (leg index 2) of `fpr-sitl demo`: config/agents/uav3.yaml plus the camera.
# The demo rewrites link.url, bus.* and the robot name into out/demo-*/config/ when --port-base is given.
# camera: source sim + device bus = frames rendered by the real-time simulator process and sent over
# zenoh (onboard/bus/camera.py, key fpr-camera/<robot>/agent/<i>/image): the agent runs the real
# pipeline, ArUco detection -> relative-pose EKF -> reconstruction -> onboard.control.
agent: 2                       # 0-based leg index; keys fpr/<robot>/agent/2/...
robot_config: config/robot.yaml
gains_config: config/gains.yaml   # onboard.control gains (thesis Table 4.1)
rate_hz: 50.0                     # control loop (thesis: 50 Hz; up to 250)
telemetry_hz: 10.0
theta0_deg: 45.0                  # leg angle reference until the operator sends one
realtime_priority: 20             # SCHED_FIFO for the loop (refused without root: a warning, normal scheduling)
link:
  url: udp://127.0.0.1:14542     # PX4 SITL onboard link: sends to 14540 + i
  sysid: 3                       # the vehicle's MAV_SYS_ID (ours is the same)
  heartbeat_hz: 1.0
  timeout_s: 1.0                  # nothing from PX4 this long: link lost, stop commanding
  offboard_prestream_s: 0.5       # PX4 needs the setpoint stream before OFFBOARD
  streams_hz:                     # requested with MAV_CMD_SET_MESSAGE_INTERVAL
    ATTITUDE_QUATERNION: 100.0
    HIGHRES_IMU: 100.0
    ODOMETRY: 50.0
    LOCAL_POSITION_NED: 10.0
    BATTERY_STATUS: 5.0           # PX4's onboard default is only 0.5 Hz
    SYS_STATUS: 2.0
    EXTENDED_SYS_STATE: 2.0
bus:
  robot: fpr
  mode: peer
  listen: ["tcp/127.0.0.1:7453"]
  connect: ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7451", "tcp/127.0.0.1:7452"]   # GCS + the other agents
  multicast_scouting: false
  lease_ms: 1000                  # a silent peer is gone after 1 s (zenoh default: 10 s)
battery:                          # f_max = a_f V + b_f (thesis Table C.1, quadrotor 3)
  a_f: 8.15
  b_f: -62.28
camera:                           # onboard.estimation.config.CameraConfig (defaults: Pi Camera V2, Table D.1)
  source: sim
  device: bus                     # from the simulator over zenoh (onboard.bus.camera.ZenohCamera)
  width_px: 640
  height_px: 480
  fps: 20.0
failsafe:
  peer_timeout_s: 0.2             # peers' zeta older than this: C -> NC
  c_resume_s: 0.5
  teleop_timeout_s: 1.0           # teleop silent: hold the current chi
  marker_stale_s: 0.5             # EKF staleness limit (thesis 4.4): hold + alert
  descent_after_s: 3.0            # still stale: controlled descent
  descent_rate_mps: 0.3
  offboard_wait_s: 2.0
