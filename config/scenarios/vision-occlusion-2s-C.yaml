# As vision-hover-C with the marker hidden from every camera for 2 s (frames
# rendered without it): the EKFs predict with the gyros and go stale; no crash.
name: vision-occlusion-2s-C
kind: hover
controller: C
sensing: vision
duration_s: 16.0
climb_m: 0.75
climb_time_s: 3.0
occlusion: {start_s: 8.0, end_s: 10.0}
criteria:
  after_s: 6.0
  roll_rmse_deg: 4.1
  pitch_rmse_deg: 2.9
  mean_theta_rmse_deg: 2.8
