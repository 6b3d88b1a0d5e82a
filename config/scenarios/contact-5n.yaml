# Contact at 5 N (thesis Exp. IV, Fig. 4.17): the platform climbs against a stiff
# board above it and pushes along its normal with the impedance controller
# (desired contact force 3.43); criterion on the true contact force.
name: contact-5n
kind: hover
controller: C
law: impedance
duration_s: 20.0
theta_deg: 45.0
climb_m: 1.0
climb_time_s: 4.0
board: {center_m: [0.0, 0.0, 1.391], half_size_m: [0.6, 0.6, 0.01]}
contact: {force_n: 5.0, start_s: 6.0}
criteria:
  after_s: 10.0
  contact_rmse_n: 0.5
