# One pvc_tee on the table, scanned with the default camera and arc.
name: pvc_tee
seed: 0
objects:
  - model: pvc_tee
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
