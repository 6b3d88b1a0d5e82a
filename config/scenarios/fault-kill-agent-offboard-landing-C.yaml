# kill -9 of agent 1 for good, with the failsafe landing flown in OFFBOARD
# (failsafe.landing "offboard": a PX4 without a horizontal position cannot hold a
# corner in AUTO.LAND) and the timeouts of that design: the others land in NC at
# MPC_LAND_SPEED after failsafe.peer_lost_s (1.5 s), agent 1's PX4 holds the last
# setpoint until COM_OF_LOSS_T (2 s), then lands. Its leg swings: not level on this
# plant (docs/failsafes.md "What cannot be flown level"); the limit below is what
# the issue asks, and this scenario fails it.
name: fault-kill-agent-offboard-landing-C
kind: hover
controller: C
duration_s: 22.0
theta_deg: 45.0
climb_m: 0.75
climb_time_s: 3.0
faults:
  - {kind: agent, agent: 1, start_s: 8.0}
agent: {failsafe: {landing: offboard, peer_lost_s: 1.5}}
offboard_loss_timeout_s: 2.0
criteria:
  after_s: 5.0
  tilt_max_deg: 30.0
  touchdown_speed_max_mps: 1.0
  all_disarmed: true
