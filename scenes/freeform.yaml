# One freeform on the table, scanned with the default camera and arc (a shape of issue 14: docs/models.md).
name: freeform
seed: 0
objects:
  - model: freeform
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
