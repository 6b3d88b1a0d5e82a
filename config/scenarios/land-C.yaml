# Take off, hold, land on the operator's `land` (thesis 4.4.1 start/end of every
# flight): the shipped agents descend at failsafe.descent_rate_mps, slow to
# landing.slow_rate_mps in the last landing.slow_below_m, feel the ground,
# ramp their thrust down together, and disarm once the autopilot's PX4-like
# land detector says landed.
name: land-C
kind: hover
controller: C
duration_s: 18.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
control_rate_hz: 20.0
land_at_s: 8.0
criteria:
  after_s: 5.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
  touchdown_speed_max_mps: 0.3
  landing_to_disarm_max_s: 7.5   # 5.9 s measured; the ramp held ramp_wait_s (3 s) by mistake gave 8.9 s
  tilt_max_deg: 15.0
