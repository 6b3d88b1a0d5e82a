# Robustness of the full onboard pipeline (config/scenarios/vision-hover-C.yaml:
# synthetic cameras -> ArUco -> EKF -> reconstruction -> C-controller) to camera
# latency and dropouts, a cut of the peer links (the C -> NC fallback, 4.3.2) at a
# random time and length (0.2-3.7 s; flown through in NC: the agents' failsafe is the
# "offboard" design with long timeouts here, so the cut never lands the robot), and the seeds of the camera noise,
# the pose noise and the autopilots' estimators. 12 runs of 12 s (vision runs are ~5x
# slower than truth-noise ones: several minutes on two workers).
#   fpr-sitl campaign config/campaigns/vision-robustness.yaml --workers 2
name: vision-robustness
scenario: config/scenarios/vision-hover-C.yaml
runs: 12
seed: 7
overrides:
  scenario: {duration_s: 12.0, offboard_loss_timeout_s: 6.0,
             agent: {failsafe: {landing: offboard, peer_lost_s: 5.0}}}
parameters:
  - {path: sitl.cameras.seed, dist: seed}
  - {path: sitl.noise.seed, dist: seed}
  - {path: scenario.seed, dist: seed}
  - {path: sitl.cameras.latency_s, dist: uniform, low: 0.01, high: 0.08, name: camera_latency_s}
  - {path: sitl.cameras.dropout_prob, dist: uniform, low: 0.0, high: 0.15, name: camera_dropout}
  - {path: scenario.comm_cut.start_s, dist: uniform, low: 6.5, high: 9.0, name: cut_start_s}
  - {path: scenario.comm_cut.end_s, dist: uniform, low: 9.2, high: 10.2, name: cut_end_s}
metrics: [roll_deg, pitch_deg, mean_theta_deg, tilt_max_deg]
worst_by: roll_deg
