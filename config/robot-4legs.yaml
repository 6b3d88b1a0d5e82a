# A four-leg FPR: the thesis prototype (Table B.1) with a fourth leg and quadrotor.
# Not a built robot: the same platform, legs and quadrotor type as config/robot.yaml,
# the legs evenly spread (alpha_i = 2 pi (i-1)/4: 0, 90, 180, 270 deg). At theta = 45 deg
# neighbouring quadrotors are 1.22 m apart (three legs: 1.50 m), clear of each
# other's 0.45 m rotor disc. Every program takes its n from n_legs here:
#   fpr-sitl demo --robot config/robot-4legs.yaml
# (the simulator's config/sitl.yaml has a battery truth for each quadrotor).
# Units as config/robot.yaml.
name: fpr-4legs
n_legs: 4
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
  masses: [1.007, 1.028, 1.018, 1.018] # m_b,1..3 of Table B.1; the fourth as the third
  joint_offset: 0.069           # d
  yaw_constant_deg: 45.0        # beta
  thrust_max: 25.0              # f_max [N]
  tilt_max_deg: 35.0            # gamma_max
  inertia: [[0.0105, 0.0, 0.0], [0.0, 0.0105, 0.0], [0.0, 0.0, 0.0195]]
  arm_length: 0.17
