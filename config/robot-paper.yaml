# FPR of the wrench-capability paper, Table 1 (m_p, m_l, m_d1..3, l, r_p, r_l),
# with f_max = 25 N and gamma_max = 35 deg (paper sec. 4).
# The paper gives no inertias, CoM height or joint offset: those are taken
# from the thesis, Table B.1 (they do not enter static wrench analysis except
# through the CoMs).
name: fpr-paper
n_legs: 3
gravity: 9.81
platform:
  radius: 0.127                 # r_p
  mass: 0.215                   # m_p
  com: [0.0, 0.0, 0.0]          # paper: MP centre of mass at P
  inertia: [[5.4e-4, 0.0, 0.0], [0.0, 5.4e-4, 0.0], [0.0, 0.0, 0.001]]
legs:
  length: 1.043                 # l
  mass: 0.066                   # m_l
  com: [0.599, 0.0, 0.0]        # r_l
  inertia: [[1.6e-6, 0.0, 0.0], [0.0, 0.035, 0.0], [0.0, 0.0, 0.035]]
quadrotors:
  masses: [1.025, 1.045, 1.020] # m_d1..3
  joint_offset: 0.0
  yaw_constant_deg: 45.0
  thrust_max: 25.0
  tilt_max_deg: 35.0
  inertia: [[0.0105, 0.0, 0.0], [0.0, 0.0105, 0.0], [0.0, 0.0, 0.0195]]
  arm_length: 0.17
