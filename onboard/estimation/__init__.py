"""Onboard state estimation (thesis 4.2): pure, no devices or clocks except at the camera edge.

Modules: ``config`` (camera/marker/EKF Structs), ``camera`` (frame sources),
``render`` (synthetic marker images), ``aruco`` (detection + pose, 4.2),
``transforms`` (4.1–4.3), ``ekf`` (relative-pose EKF, 4.4–4.16),
``reconstruct`` (θ, flat frames, ζ, robot state, χ; 4.17–4.25, 4.31, 4.36),
``pipeline`` (one agent's detector + EKF + reconstruction), ``synthetic``
(ground-truth motion for tests), ``max_thrust`` (App. C observer).
"""
