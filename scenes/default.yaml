# Default scan: a PVC tee on the table, scanned along a 120-degree arc (ASUS Xtion-like camera).
# Every key is optional; see scanbot/config.py for the schema and defaults.
name: default
seed: 0
objects:
  - model: pvc_tee
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
camera:
  width: 640
  height: 480
  fx: 570.3
  fy: 570.3
  rate_hz: 30.0
  T_tool_cam:
    translation_m: [0.0, -0.065, 0.035]
    rpy_deg: [0.0, 0.0, 0.0]
trajectory:
  standoff_m: 0.45
  elevation_deg: 55.0
  azimuth_start_deg: 120.0
  azimuth_end_deg: 240.0
  duration_s: 4.7
  frames: 140
  keyframes: 15
