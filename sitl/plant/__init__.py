"""The physical plant of the simulator: a MuJoCo model of the FPR."""
