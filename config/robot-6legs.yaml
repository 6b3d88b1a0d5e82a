# A six-leg FPR: the thesis prototype (Table B.1) with six legs and quadrotors.
# Not a built robot: the same platform, legs and quadrotor type as config/robot.yaml,
# the legs evenly spread (alpha_i = 2 pi (i-1)/6: 0, 60, ..., 300 deg). At theta = 45 deg
# neighbouring quadrotors are 0.86 m apart (three legs: 1.50 m), clear of each other's
# 0.45 m rotor disc down to theta ~ 65 deg. Every program takes its n from n_legs here:
#   fpr-sitl --robot config/robot-6legs.yaml --sitl config/campaigns/sitl-6legs.yaml scenario ...
# (the simulator needs one battery truth per quadrotor: config/campaigns/sitl-6legs.yaml).
# Units as config/robot.yaml.
name: fpr-6legs
n_legs: 6
gravity: 9.81
platform:
  radius: 0.127                 # r (Table B.1)
  mass: 0.250                   # m_p
  com: [0.0, 0.0, 0.010]        # s_p
  inertia: [[5.4e-4, 0.0, 0.0], [0.0, 5.4e-4, 0.0], [0.0, 0.0, 0.001]]
legs:
  length: 1.043                 # l
  mass: 0.066                   # m_l
  com: [0.599, 0.0, 0.0]        # s_l
  inertia: [[1.6e-6, 0.0, 0.0], [0.0, 0.035, 0.0], [0.0, 0.0, 0.035]]
quadrotors:
  masses: [1.007, 1.028, 1.018, 1.007, 1.028, 1.018] # m_b,1..3 of Table B.1, twice
  joint_offset: 0.069           # d
  yaw_constant_deg: 45.0        # beta
  thrust_max: 25.0              # f_max [N]
  tilt_max_deg: 35.0            # gamma_max
  inertia: [[0.0105, 0.0, 0.0], [0.0, 0.0105, 0.0], [0.0, 0.0, 0.0195]]
  arm_length: 0.17
