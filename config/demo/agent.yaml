# Every agent of `fpr-sitl demo` (onboard.runtime.config.AgentConfig): config/agents/uavN.yaml
# plus the camera. The demo writes agent i's effective copy, out/demo-*/config/uav<i+1>.yaml, for
# each of the robot's n_legs legs, filling in what differs per agent or run: agent (i),
# link.url (the ports), link.sysid (the simulator's sysid_base + i), bus.robot / listen /
# connect (the ports: the GCS and the other agents), robot_config (--robot), gains_config
# (resolved), battery (the simulator's true battery of quadrotor i, config/sitl.yaml: the
# demo's agents are perfectly calibrated).
# camera: source sim + device bus = frames rendered by the real-time simulator process and sent over
# zenoh (onboard/bus/camera.py, key fpr-camera/<robot>/agent/<i>/image): the agent runs the real
# pipeline, ArUco detection -> relative-pose EKF -> reconstruction -> onboard.control.
gains_config: config/gains.yaml   # onboard.control gains (thesis Table 4.1)
rate_hz: 50.0                     # control loop (thesis: 50 Hz; up to 250)
telemetry_hz: 10.0
theta0_deg: 45.0                  # leg angle reference until the operator sends one
realtime_priority: 20             # SCHED_FIFO for the loop (refused without root: a warning, normal scheduling)
link:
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
  mode: peer
  multicast_scouting: false
  lease_ms: 1000                  # a silent peer is gone after 1 s (zenoh default: 10 s)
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
  peer_lost_s: 0.5                # a peer silent this long in flight: lost, the robot lands
  landing: autopilot              # failsafe landing by every PX4's AUTO.LAND (needs a horizontal position on PX4;
                                  # else offboard + peer_lost_s 1.5 + COM_OF_LOSS_T 2: docs/failsafes.md)
