# Agent 2 of the FPR (thesis quadrotor 2, leg index 1) — onboard.runtime.config.AgentConfig.
# Embedded default: everything on one machine (SITL). On a Raspberry Pi, set
# link.url to the PX4 port (udp://:14540 on Ethernet, serial:///dev/ttyAMA0:921600
# on TELEM2) and the bus to TLS + the role table (docs/security.md): bus.listen/connect
# tls/..., bus.tls: {} (fpr-deploy installs /etc/fpr/tls/{ca.pem,node.pem,node.key}),
# bus.access_control: config/zenoh/field-tls.json5; and for the link
# link.autopilot_address: <PX4's ip>:14580, link.signing_key: /etc/fpr/tls/mavlink.key.
# A bus beyond loopback without them is refused at start (unless bus.insecure: true).
agent: 1                       # 0-based leg index; keys fpr/<robot>/agent/1/...
robot_config: config/robot.yaml
gains_config: config/gains.yaml   # onboard.control gains (thesis Table 4.1)
rate_hz: 50.0                     # control loop (thesis: 50 Hz; up to 250)
telemetry_hz: 10.0
theta0_deg: 45.0                  # leg angle reference until the operator sends one
# steady loop (onboard/runtime/realtime.py); qualify a new machine first with
#   python -m onboard.runtime.stallprobe --duration 60   (stalls >= 4 ms = overruns at 250 Hz)
realtime_priority: 0              # SCHED_FIFO 1..99 for the loop (root or CAP_SYS_NICE); 0: normal
lock_memory: true                 # mlockall on fault (root or LimitMEMLOCK=infinity): nothing paged out
blas_threads: 1                   # numpy's BLAS pool; 1: no hand-over to a worker inside a tick
link:
  url: udp://127.0.0.1:14541     # PX4 SITL onboard link: sends to 14540 + i
  sysid: 2                       # the vehicle's MAV_SYS_ID (ours is the same)
  heartbeat_hz: 1.0
  timeout_s: 0.5                  # nothing from PX4 this long: link lost, stop commanding (its PX4 lands it)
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
  listen: ["tcp/127.0.0.1:7452"]
  connect: ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7451"]   # the GCS + uav1; uav3 dials this one (one dialler per link)
  gossip: false                   # every link listed: gossip on made a dead link deafen a node (docs/failsafes.md, "Bus")
  connect_retry_s: 0.2            # a lost or restarted peer is dialled again within 0.2 s
  multicast_scouting: false
  lease_ms: 1000                  # a silent peer is gone after 1 s (zenoh default: 10 s)
battery:                          # f_max = a_f V + b_f (thesis Table C.1, quadrotor 2)
  a_f: 8.22
  b_f: -64.01
failsafe:
  peer_timeout_s: 0.2             # peers' zeta older than this: C -> NC
  c_resume_s: 0.5
  teleop_timeout_s: 1.0           # teleop silent: hold the current chi
  marker_stale_s: 0.5             # EKF staleness limit (thesis 4.4): hold + alert
  descent_after_s: 3.0            # still stale: controlled descent
  descent_rate_mps: 0.3
  offboard_wait_s: 2.0
  peer_lost_s: 0.5                # a peer silent this long in flight: lost, the robot lands
  landing: autopilot              # failsafe landing by every PX4's AUTO.LAND (needs a horizontal position on PX4;
                                  # else offboard + peer_lost_s 1.5 + COM_OF_LOSS_T 2: docs/failsafes.md)
