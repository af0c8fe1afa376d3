# A PVC elbow in a bin with three other parts dropped apart from it: no part hides it.
# docs/clutter.md; scripts/docs/clutter_results.py runs every scenes/clutter_*.yaml.
name: clutter_pvc_elbow
seed: 0
objects:
  - model: pvc_elbow
    position_xy_m: [0.55, 0.0]
    rpy_deg: [0.0, 0.0, 25.0]
segmentation:
  method: depth
clutter:
  count: 3
  spread_m: 0.18
  clearance_m: 0.0
  bin_size_xy_m: [0.5, 0.4]
estimators:
  line2d:
    # score the template features a neighbour in front hides as unknown (docs/line2d.md)
    max_occluded_fraction: 0.3
