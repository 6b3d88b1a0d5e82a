# Short scripted operator (`fpr-sitl demo --short`, the end-to-end test): same phases as
# script.yaml, compressed.
- {t: 2.0, event: arm}
- {t: 3.5, event: offboard}
- {t: 4.5, axes: {vz: 1.0}}
- {t: 7.0, axes: {vz: 0.0}}
- {t: 12.0, set: {roll: 5.0}}
- {t: 16.0, set: {roll: 0.0, theta: 53.0}}
- {t: 20.0, set: {theta: 45.0}}
- {t: 22.0, axes: {vx: 0.6}}
- {t: 25.0, axes: {vx: 0.0}}
- {t: 26.5, event: land}
- {t: 35.0, end: true}
