# As hover-45, with the spherical joint offset d = 6.9 cm, beta = 45 deg of
# Table B.1 (thesis 2.3.3): a disturbance torque the attitude controller rejects (2.5.5).
name: hover-45-joint-offset
kind: hover
duration_s: 12.0
theta_deg: 45.0
joint_offset: true
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
  position_rmse_m: 0.10
