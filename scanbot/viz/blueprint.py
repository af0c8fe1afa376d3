"""The layouts stored in each recording (Rerun blueprints), so that it opens ready to read."""

from __future__ import annotations

import numpy as np

from scanbot.lazy import lazy_module
from scanbot.viz.rerun_log import IMAGE

rrb = lazy_module("rerun.blueprint")

# the collision meshes double the visuals; the depth image would fill the 3D view with the table
HIDDEN = ["- /world/robot/ur5/collision_geometries/**", f"- /{IMAGE}/depth"]


def _scene_3d(
    centre_base: np.ndarray, *, name: str, contents: list[str], lift_m: float = 0.0, zoom: float = 1.0
):
    """A 3D view framed on the object: the eye 0.37 m off (/ ``zoom``), above it and to the
    robot's side, looking ``lift_m`` above the object (at the labels stacked over it)."""
    target = np.asarray(centre_base, float) + np.array([0.0, 0.0, lift_m])
    eye = target + np.array([-0.22, -0.22, 0.2]) / zoom
    return rrb.Spatial3DView(
        name=name,
        origin="/world",
        contents=contents,
        eye_controls=rrb.EyeControls3D(position=eye, look_target=target, eye_up=[0.0, 0.0, 1.0]),
    )


def _camera_views(overlays: list[str]) -> list:
    return [
        rrb.Spatial2DView(
            name="camera: RGB + estimates", origin=f"/{IMAGE}", contents=["+ $origin/rgb", *overlays]
        ),
        rrb.Spatial2DView(name="depth", origin=f"/{IMAGE}", contents=["+ $origin/depth"]),
        rrb.Spatial2DView(
            name="masks (truth, colour segmentation)",
            origin=f"/{IMAGE}",
            contents=["+ $origin/rgb", "+ $origin/mask", "+ $origin/segmentation"],
        ),
    ]


def scan_blueprint(centre_base: np.ndarray):
    """The scene in 3D beside the camera's images, on the ``frame`` timeline."""
    return rrb.Blueprint(
        rrb.Horizontal(
            _scene_3d(centre_base, name="scene", contents=["+ /world/**", *HIDDEN]),
            rrb.Tabs(*_camera_views([])),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="frame"),
        collapse_panels=False,
    )


def _plots(estimators: list[str], strategies: list[str]):
    """Per-view errors, scores and the fusion strategies' traces as time series on ``frame``."""

    def each(*leaves: str) -> list[str]:
        return [f"+ /metrics/{n}/{leaf}" for n in estimators for leaf in leaves]

    return rrb.Tabs(
        rrb.TimeSeriesView(name="rotation error (deg)", origin="/metrics", contents=each("rot_err_deg")),
        rrb.TimeSeriesView(name="translation error (mm)", origin="/metrics", contents=each("trans_err_mm")),
        rrb.TimeSeriesView(
            name="scores, confidences",
            origin="/metrics",
            contents=[
                *each("score", "icp_fitness", *[f"{s}_confidence" for s in strategies]),
                "+ /metrics/reconstruction/**",
            ],
        ),
        rrb.TimeSeriesView(
            name="HMM states (sector index)",
            origin="/metrics",
            contents=each(*[f"{s}_state" for s in strategies]),
        ),
        rrb.TimeSeriesView(
            name="particle spread (mm)",
            origin="/metrics",
            contents=each(*[f"{s}_spread_mm" for s in strategies]),
        ),
    )


def run_blueprint(
    centre_base: np.ndarray,
    estimators: list[str],
    image_estimators: list[str],
    strategies: list[str],
    *,
    active: tuple[str | int, str | int] = (0, 0),
):
    """The 3D scene (the truth and each multi-view estimate) and the time series on the left; on
    the right the camera (RGB with every estimate's outline, depth, masks, the image estimators'
    matches) and one 3D tab per estimator (all its estimates, its per-view candidates, its fusion
    strategies' votes and particles), the results table and the log. Opens on the ``frame``
    timeline. ``active``: the open tab of the camera tabs and of the estimator tabs."""
    per_estimator = [
        _scene_3d(
            centre_base,
            name=name,
            contents=[
                "+ /world/objects/**",
                "+ /world/reconstruction/model",
                f"+ /world/estimates/{name}/**",
                f"+ /world/views/{name}/**",
                f"+ /world/fusion/{name}/**",
            ],
            lift_m=0.05,  # the seven labels (one per mode) stack ~0.14 m over the object
            zoom=0.8,
        )
        for name in estimators
    ]
    image_tabs = [
        rrb.Spatial2DView(
            name=f"{name}: matches",
            origin=f"/{IMAGE}",
            contents=["+ $origin/rgb", f"+ $origin/overlay/{name}/**"],
        )
        for name in image_estimators
    ]
    scene = _scene_3d(
        centre_base,
        name="scene: truth and the multi-view estimates",
        contents=[
            "+ /world/**",
            *HIDDEN,
            "- /world/views/**",
            "- /world/fusion/**",
            "- /world/estimates/**",
            *[f"+ /world/estimates/{n}/multi/**" for n in estimators],
        ],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, _plots(estimators, strategies), row_shares=[3, 2]),
            rrb.Vertical(
                rrb.Tabs(*_camera_views(["+ $origin/overlay/**"]), *image_tabs, active_tab=active[0]),
                rrb.Tabs(
                    *per_estimator,
                    rrb.TextDocumentView(name="results", origin="/summary"),
                    rrb.TextLogView(name="log", origin="/log"),
                    active_tab=active[1],
                ),
                row_shares=[1, 1],
            ),
            column_shares=[1, 1],
        ),
        rrb.TimePanel(timeline="frame"),
        collapse_panels=False,
    )
