"""``fpr-calibrate-extrinsics``: Table D.1 transforms without motion capture (issue 20).

:mod:`.handeye` the pure estimation (camera↔body by pivot hand-eye, marker↔
platform from the pivots of several agents, bootstrap confidence intervals,
excitation check), :mod:`.recording` the samples from an MCAP recording,
:mod:`.cli` the program.
"""
