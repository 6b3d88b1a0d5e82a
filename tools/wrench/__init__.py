"""``fpr-wrench``: wrench-capability analysis from the command line (thin layer over ``onboard.wrench``)."""
