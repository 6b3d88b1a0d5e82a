# The envelope scenario (config/scenarios/envelope-sweep-C.yaml: the operator asks for
# theta = 5 deg, the ground station's envelope on onboard.wrench's zeta stops the legs
# where zeta = 6 N) flown by the 6-leg robot (config/robot-6legs.yaml): the shipped
# agents in lockstep SITL, exact margins for n > 3 (onboard/wrench/facets.py).
# Two runs: the scenario file's threshold (6 N, 17.5 % of the three-leg robot's weight) and
# the same 17.5 % of this robot's weight (11.6 N); pose-noise / estimator seeds drawn per run.
#   fpr-sitl campaign config/campaigns/envelope-6legs.yaml --workers 1
name: envelope-6legs
scenario: config/scenarios/envelope-sweep-C.yaml
robot: config/robot-6legs.yaml
sitl: config/campaigns/sitl-6legs.yaml
runs: 1
seed: 6
overrides:
  scenario:
    ground_station:
      teleop: {n_legs: 6, rate_hz: 10.0}  # the file's teleop is for three legs; 10 Hz and 18 s:
                                          # fewer envelope bisections (~0.2 s per margin at n = 6)
    duration_s: 18.0
parameters:
  - {path: scenario.ground_station.envelope_threshold_n, dist: grid, values: [6.0, 11.6]}
  - {path: scenario.seed, dist: seed}
  - {path: sitl.noise.seed, dist: seed}
metrics: [margin_min_n, saturated_fraction, height_min_m, roll_deg, pitch_deg, mean_theta_deg, tilt_max_deg]
worst_by: roll_deg
