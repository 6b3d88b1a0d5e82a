# Example `camera:` section of an agent config (onboard.estimation.config.CameraConfig).
# Raspberry Pi Camera V2 at 640x480 (thesis 4.4), nominal values. Replace them with
# your camera's calibration: `fpr-calibrate-camera PHOTOS/ --config THIS.yaml` (ChArUco
# views; writes width_px..distortion) and the mounting with `fpr-calibrate-extrinsics`
# (bench recording, no motion capture; writes body_T_camera into the agent configs'
# camera: sections); both take --dry-run to show the change first.
source: picamera2          # picamera2 | v4l2 | sim
device: "0"                # picamera2 camera number, or V4L2 index / path (/dev/video0)
width_px: 640
height_px: 480
fps: 20.0
fx_px: 530.0               # nominal: 62.2 deg horizontal field of view
fy_px: 530.0
cx_px: 320.0
cy_px: 240.0
distortion: []             # OpenCV [k1, k2, p1, p2, k3] or empty
body_T_camera:             # bi_T_Ci, thesis Table D.1 (cm, ZXZ Euler rad per A.73)
  translation_cm: [8.45, -9.35, 0.79]
  euler_zxz_rad: [1.561, 0.708, 0.829]
