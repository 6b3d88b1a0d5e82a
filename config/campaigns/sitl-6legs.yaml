# Simulator truths for the six-leg robot (config/robot-6legs.yaml): config/sitl.yaml with
# six battery truths. The agents never read this file. See sitl/config.py.
physics:
  timestep: 0.001            # 1 kHz
  hinge_damping: 0.002       # N m s/rad
  hinge_frictionloss: 0.001  # N m
  ball_damping: 0.0005       # N m s/rad
  ground: true
  joint_offset: false        # true: spherical joint at d, beta of robot.yaml (thesis 2.3.3)
rotors:
  drag_to_thrust: 0.016      # c_Q / c_T [m] (3.41)
  time_constant: 0.03        # first-order motor lag [s]
battery:                     # true f_max = a_f V + b_f (C.2), Table C.1, one per quadrotor of
  a_f: [8.02, 8.22, 8.15, 8.02, 8.22, 8.15]          # config/robot-6legs.yaml (Table C.1's three, twice)
  b_f: [-61.66, -64.01, -62.28, -61.66, -64.01, -62.28]
  cells: 3
  cell_full_v: 4.2
  cell_empty_v: 3.5
  capacity_mah: 4000
  internal_resistance_ohm: 0.03
  power_coefficient: 7.0     # W / N^1.5 per rotor (~150 W hover per quadrotor)
  initial_charge: 1.0
autopilot:
  rate_hz: 250               # attitude + rate loops (3.39-3.40)
  offboard_loss_timeout_s: 0.3   # COM_OF_LOSS_T: short, before a lost agent's leg swings (docs/failsafes.md)
  land_speed_mps: 0.5        # MPC_LAND_SPEED: AUTO.LAND descent; the agents' failsafe descent follows it
  xy_p: 2.0                  # MPC_XY_P, MPC_XY_VEL_P_ACC: the top of PX4's ranges, so that in a
  xy_vel_p: 5.0              # failsafe AUTO.LAND every quadrotor holds its corner (docs/failsafes.md)
  max_tilt_deg: 60.0
  gains:                     # per body axis x, y, z (FLU); PX4 names: MC_*_P = 1/tau, MC_*RATE_P/I/D
    tau: [0.15, 0.15, 0.35]          # (3.39) [s]
    rate_max: [3.8, 3.8, 3.5]        # [rad/s]
    kp: [0.15, 0.15, 0.2]            # (3.40) [N m / (rad/s)]
    ki: [0.2, 0.2, 0.1]
    kd: [0.003, 0.003, 0.0]
    integrator_limit: [0.3, 0.3, 0.3]  # [N m]
noise:                       # thesis 4.4.1: 2 cm / 2 deg on the camera pose (camera side)
  gyro_rad_s: 0.003
  gyro_bias_rad_s: 0.002
  accel_m_s2: 0.05
  attitude_deg: 0.5
  velocity_m_s: 0.02
  position_m: 0.02
  seed: 1
mavlink:
  remote_host: 127.0.0.1
  remote_port_base: 14540    # PX4 offboard port: agent i listens on 14540 + i
  local_port_base: 14580     # autopilot i binds 14580 + i (PX4 SITL's -u port)
  sysid_base: 1
cameras:                     # synthetic onboard cameras (sitl/camera.py)
  enabled: false             # lockstep tests and benchmarks run with cameras off
  rate_hz: 20
  latency_s: 0.03
  noise_std: 2.0             # gray levels
  exposure_s: 0.008          # motion blur
  dropout_prob: 0.02
  lighting_gain_std: 0.08
  lighting_time_s: 3.0
  occlusions: []             # e.g. [{start_s: 10, end_s: 12, agents: [0]}]
  seed: 7
world:                       # disturbances and objects (sitl/world.py); scenarios add their own
  wind: {enabled: false, mean_m_s: [0.0, 0.0, 0.0], gust_std_m_s: 1.0, gust_time_s: 2.0,
         quad_drag: 0.03, platform_drag: 0.01, seed: 3}
  payloads: []               # e.g. [{mass_kg: 0.2, attach_s: 10.0, offset_m: [0, 0, -0.1]}]
  board: null                # e.g. {center_m: [0, 0, 2.0], half_size_m: [0.5, 0.5, 0.01]}
