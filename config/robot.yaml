# FPR prototype of the thesis, Table B.1 (Appendix B).
# Units: SI (m, kg, kg m^2); angles in degrees where the field name says _deg.
# Inertias are full 3x3 tensors at the origin of the body's own frame
# (Khalil's convention, thesis eqs 2.31-2.32): the platform's at P (F_p),
# the leg's at the revolute joint A_i (F_li, leg along x).
name: fpr-thesis
n_legs: 3
gravity: 9.81
platform:
  radius: 0.127                 # r
  mass: 0.250                   # m_p
  com: [0.0, 0.0, 0.010]        # s_p
  inertia: [[5.4e-4, 0.0, 0.0], [0.0, 5.4e-4, 0.0], [0.0, 0.0, 0.001]]
legs:
  length: 1.043                 # l
  mass: 0.066                   # m_l
  com: [0.599, 0.0, 0.0]        # s_l
  inertia: [[1.6e-6, 0.0, 0.0], [0.0, 0.035, 0.0], [0.0, 0.0, 0.035]]
  # alpha_deg: [0, 120, 240]    # default: the paper's 2*pi*(i-1)/n
quadrotors:
  masses: [1.007, 1.028, 1.018] # m_b,1..3
  joint_offset: 0.069           # d
  yaw_constant_deg: 45.0        # beta
  thrust_max: 25.0              # f_max [N] (paper sec. 4, measured in flight)
  tilt_max_deg: 35.0            # gamma_max (paper sec. 4)
  # Not in Table B.1: estimates for a 1 kg quadrotor on a 34 cm frame,
  # used by the simulator only.
  inertia: [[0.0105, 0.0, 0.0], [0.0, 0.0105, 0.0], [0.0, 0.0, 0.0195]]
  arm_length: 0.17
