# A can on the open table (no bin) with six parts scattered around it.
# docs/clutter.md; scripts/docs/clutter_results.py runs every scenes/clutter_*.yaml.
name: clutter_can
seed: 0
objects:
  - model: can
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
segmentation:
  method: depth
clutter:
  count: 6
  spread_m: 0.2
  clearance_m: -0.02
estimators:
  line2d:
    # score the template features a neighbour in front hides as unknown (docs/line2d.md)
    max_occluded_fraction: 0.3
