# One pvc_junction_box on the table, scanned with the default camera and arc.
name: pvc_junction_box
seed: 0
objects:
  - model: pvc_junction_box
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
