# Scripted operator of the demo's fault runs (`fpr-sitl demo --fault SPEC`, sitl/demo_faults.py;
# docs/failsafes.md "Real processes"): take off and hover level at theta = 45 deg, no attitude
# or stick steps, so the platform's tilt is the fault's doing. A fault at t = 10 s strikes
# 3 s into the hover (~0.75 m up); a robot that flies through it is landed at t = 24 s.
- {t: 2.0, event: arm}
- {t: 3.5, event: offboard}
- {t: 4.5, axes: {vz: 1.0}}
- {t: 7.0, axes: {vz: 0.0}}
- {t: 24.0, event: land}
- {t: 32.0, end: true}
