# Payload pick-up (thesis Exp. II / 4.4.2, Fig. 4.14): a 400 g load is attached
# to the platform mid-flight; the impedance controller (Table 4.5 gains) with
# the first-order wrench observer estimates the external force; a scripted
# operator holds the platform near its hover point by teleop velocity.
name: payload-400g-impedance
kind: hover
controller: C
law: impedance
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
operator: {target_m: [0.0, 0.0, 1.5], start_s: 4.0, gain: 1.5, max_speed: 0.6}
payloads:
  - {mass_kg: 0.4, attach_s: 8.0, offset_m: [0.0, 0.0, -0.10]}
criteria:
  after_s: 14.0
  payload_estimate_rel_err: 0.10
  roll_rmse_deg: 5.0
  pitch_rmse_deg: 4.2
  mean_theta_rmse_deg: 3.8
