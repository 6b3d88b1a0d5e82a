# Robustness of the C-controller hover (config/scenarios/hover-45-C.yaml) to
# the disturbances a lab randomizes: pose-noise and estimator seeds, wind,
# an unknown payload (a mass and CoM error: the agents' model does not have it),
# thrust-calibration errors (the true battery law of two quadrotors scaled
# against the agents' a_f), camera latency and dropouts (vision sensing only),
# and the leg angle on a grid. 3 leg angles x 8 draws = 24 runs.
#   fpr-sitl campaign config/campaigns/hover-robustness.yaml            # LocalCluster, 2 workers
#   fpr-sitl campaign config/campaigns/hover-robustness.yaml --scheduler tcp://HOST:8786
name: hover-robustness
scenario: config/scenarios/hover-45-C.yaml
robot: config/robot.yaml
sitl: config/sitl.yaml
runs: 8
seed: 2026
overrides:
  scenario: {duration_s: 10.0, criteria: {after_s: 5.0}}
  sitl:
    world:
      payloads: [{mass_kg: 0.001, attach_s: 0.0, offset_m: [0.0, 0.0, -0.05]}]
parameters:
  - {path: scenario.seed, dist: seed}
  - {path: sitl.noise.seed, dist: seed}
  - {path: scenario.theta_deg, dist: grid, values: [35.0, 45.0, 55.0]}
  - {path: scenario.wind.enabled, dist: choice, values: [true]}
  - {path: scenario.wind.mean_m_s.0, dist: uniform, low: -3.0, high: 3.0, name: wind_x_mps}
  - {path: scenario.wind.gust_std_m_s, dist: uniform, low: 0.0, high: 1.5, name: gust_std_mps}
  - {path: sitl.world.payloads.0.mass_kg, dist: uniform, low: 0.001, high: 0.3, name: payload_kg}
  - {path: sitl.world.payloads.0.offset_m.0, dist: normal, mean: 0.0, std: 0.03, name: payload_dx_m}
  - {path: sitl.battery.a_f.0, dist: normal, mean: 1.0, std: 0.03, op: scale, name: thrust_cal_1}
  - {path: sitl.battery.a_f.1, dist: normal, mean: 1.0, std: 0.03, op: scale, name: thrust_cal_2}
metrics: [roll_deg, pitch_deg, mean_theta_deg, tilt_max_deg]
worst_by: roll_deg
