# A PVC tee in a bin with four other parts dropped around it, some leaning on it.
# docs/clutter.md; scripts/docs/clutter_results.py runs every scenes/clutter_*.yaml.
name: clutter_pvc_tee
seed: 0
objects:
  - model: pvc_tee
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
segmentation:
  method: depth
clutter:
  count: 4
  spread_m: 0.14
  clearance_m: -0.04
  bin_size_xy_m: [0.5, 0.4]
estimators:
  line2d:
    # score the template features a neighbour in front hides as unknown (docs/line2d.md)
    max_occluded_fraction: 0.3
