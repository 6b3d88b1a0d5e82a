# Scripted operator of `fpr-sitl demo` (gcs.teleop.script): times in seconds from the
# start of the ground station. Sticks in [-1, 1] (shaped by config/demo/gcs.yaml: vz max
# 0.3 m/s, vx/vy max 0.5 m/s, expo 0.3), values in degrees.
# Phases (the demo's checks read them from this file): take-off = first vz > 0 after
# offboard until vz = 0; hold = from 2 s after that to the first set/axes step;
# each `set` is checked 2.5 s after it; land -> touchdown -> disarm by the agents.
- {t: 2.0, event: arm}
- {t: 4.0, event: offboard}
- {t: 5.0, axes: {vz: 1.0}}                 # take off: climb ~0.3 m/s for 3 s
- {t: 8.0, axes: {vz: 0.0}}
# hold the configuration (level platform, legs at 45 deg) for 8 s
- {t: 16.0, set: {roll: 5.0}}
- {t: 21.0, set: {roll: 0.0, pitch: 5.0}}
- {t: 26.0, set: {pitch: 0.0, theta: 55.0}}
- {t: 31.0, set: {theta: 45.0}}
- {t: 35.0, axes: {vx: 0.6}}                # translate ~0.25 m/s for 3 s
- {t: 38.0, axes: {vx: 0.0}}
- {t: 39.0, axes: {vy: 0.6}}
- {t: 42.0, axes: {vy: 0.0}}
- {t: 44.0, event: land}
- {t: 54.0, end: true}
