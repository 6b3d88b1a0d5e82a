# Gains of the onboard controllers (onboard/control).
# Groups: platform position x/y and z, platform orientation about body x/y and z,
# legs (the same gains on every leg angle).
# Schema: onboard/control/config.py (ControlGains); load with onboard.control.load_gains.

# Default high-level law: pid (PID computed torque, 4.27-4.28) or impedance (4.33-4.34).
law: pid

# Thesis Table 4.1, decentralized columns. The "*" entries (terms not available
# in the decentralized controller: position and yaw errors are unknown, 4.29) are 0.
# integral_limit: anti-windup bound on each component of the integrated error [rad s]
# (not in the thesis, which only says the integral is saturated).
# Centralized column of Table 4.1, for reference: p_xy 9/6/25, p_z 16/8/50,
# o_xy 9/6/1, o_z 9/6/0.5, legs 9/6/10 (kp/kd/ki).
pid:
  position_xy:    {kp: 0.0, kd: 9.0, ki: 0.0, integral_limit: 0.0}
  position_z:     {kp: 0.0, kd: 8.0, ki: 0.0, integral_limit: 0.0}
  orientation_xy: {kp: 9.0, kd: 6.0, ki: 1.0, integral_limit: 0.2}
  orientation_z:  {kp: 0.0, kd: 6.0, ki: 0.0, integral_limit: 0.0}
  legs:           {kp: 9.0, kd: 6.0, ki: 0.5, integral_limit: 0.4}
  freeze_integral_on_saturation: true

# Thesis Table 4.5 (decentralized impedance). Stiffness of the platform position
# and yaw is meaningless without a position/yaw measurement (Table 4.5 "*"): 0.
# Table 3.1 (centralized) has stiffness 25 on position and 15 on legs.
impedance:
  position_xy:    {mass: 5.0, damping: 10.0, stiffness: 0.0}
  position_z:     {mass: 5.0, damping: 10.0, stiffness: 0.0}
  orientation_xy: {mass: 8.0, damping: 25.0, stiffness: 25.0}
  orientation_z:  {mass: 8.0, damping: 25.0, stiffness: 0.0}
  legs:           {mass: 5.0, damping: 20.0, stiffness: 15.0}

# Momentum-based wrench observers, thesis Table 3.1 (K_O also Table 4.5).
# kind: first_order (FOWO, 3.8/4.35), second_order (SOWO, 3.13), sliding_mode (SMWO, 3.20).
observer:
  kind: first_order
  k_o:  {position: 2.0, orientation: 1.0, legs: 1.0}
  k_o1: {position: 4.0, orientation: 2.0, legs: 2.0}
  k_o2: {position: 1.0, orientation: 0.5, legs: 0.5}
  k_os: {position: 4.0, orientation: 1.0, legs: 1.0}
  k_ot: {position: 3.2, orientation: 1.6, legs: 1.6}
  epsilon: 0.01        # boundary layer of sgn* (3.21)
  max_dt: 0.1          # [s] longer gaps between steps are clamped (and counted)

# Teleop reference saturation (keeps the legs away from singular angles, 3.32).
reference:
  theta_min_deg: 15.0
  theta_max_deg: 80.0
  roll_pitch_max_deg: 30.0

# Thrust normalisation u_f = f / f_max(V), f_max = a_f V + b_f (C.1-C.2).
# Defaults: thesis Table C.1, quadrotors 1-3 in agent order.
setpoints:
  battery:
    - {a_f: 8.02, b_f: -61.66}
    - {a_f: 8.22, b_f: -64.01}
    - {a_f: 8.15, b_f: -62.28}
  f_max_min: 5.0       # [N] clamp of f_max(V) against bad voltage readings
  f_max_max: 60.0      # [N]
