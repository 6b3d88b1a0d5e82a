# As battery-sag-regulated, but the agents keep the f_max of the voltage they
# saw first (no regulation): the true thrust falls short and the robot sinks
# back to the ground — the behaviour Appendix C's regulation removes. The
# criterion checks that this degradation is really reproduced.
name: battery-sag-unregulated
kind: hover
controller: C
duration_s: 20.0
climb_m: 0.75
climb_time_s: 3.0
battery_regulation: false
battery_capacity_mah: 300
criteria:
  after_s: 3.0
  height_loss_min_m: 0.15
