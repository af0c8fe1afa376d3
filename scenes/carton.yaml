# One carton on the table, scanned with the default camera and arc (a shape of issue 14: docs/models.md).
name: carton
seed: 0
objects:
  - model: carton
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
