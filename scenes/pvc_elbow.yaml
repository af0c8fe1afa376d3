# One pvc_elbow on the table, scanned with the default camera and arc.
name: pvc_elbow
seed: 0
objects:
  - model: pvc_elbow
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
