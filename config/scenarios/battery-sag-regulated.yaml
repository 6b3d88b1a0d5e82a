# Battery sag (thesis Appendix C, Fig. 3.5) with thrust regulation: the agents
# normalise thrust with f_max = a_f V + b_f from the live voltage (C.2); a small
# battery (300 mAh) sags fast. The C-controller has no height feedback
# (Table 4.1), so any thrust error shows as a height change.
name: battery-sag-regulated
kind: hover
controller: C
duration_s: 30.0
climb_m: 0.75
climb_time_s: 3.0
battery_regulation: true
battery_capacity_mah: 300
criteria:
  after_s: 6.0
  height_min_m: 1.35
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
