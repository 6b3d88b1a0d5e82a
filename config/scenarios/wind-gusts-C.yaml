# Hover with the C-controller in a 5 m/s wind with 2 m/s gusts (quadratic drag on
# every body, sitl/world.py): the platform drifts downwind (no position
# feedback in the decentralized controllers) but attitude and legs hold.
name: wind-gusts-C
kind: hover
controller: C
duration_s: 16.0
climb_m: 0.75
climb_time_s: 3.0
wind: {enabled: true, mean_m_s: [5.0, 0.0, 0.0], gust_std_m_s: 2.0, gust_time_s: 2.0}
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
