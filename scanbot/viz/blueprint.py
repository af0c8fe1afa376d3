"""The layouts stored in each recording (Rerun blueprints), so that it opens ready to read."""

from __future__ import annotations

from scanbot.lazy import lazy_module
from scanbot.viz.framing import UP, Eye, Framing
from scanbot.viz.rerun_log import IMAGE

rrb = lazy_module("rerun.blueprint")

# the collision meshes double the visuals; the depth image would fill the 3D view with the table
HIDDEN = ["- /world/robot/ur5/collision_geometries/**", f"- /{IMAGE}/depth"]


def _scene_3d(eye: Eye, *, name: str, contents: list[str]):
    """A 3D view that opens with the eye ``eye`` (scanbot.viz.framing)."""
    return rrb.Spatial3DView(
        name=name,
        origin="/world",
        contents=contents,
        eye_controls=rrb.EyeControls3D(position=eye.position, look_target=eye.target, eye_up=UP),
    )


def _panels(*parts):
    """The layout with the side panels folded away (the views get the window) and the time
    panel folded to its playback bar (the frame slider stays)."""
    return rrb.Blueprint(
        *parts,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="frame", state="collapsed"),
    )


def _camera_views(overlays: list[str]) -> list:
    return [
        rrb.Spatial2DView(
            name="camera: RGB + estimates", origin=f"/{IMAGE}", contents=["+ $origin/rgb", *overlays]
        ),
        rrb.Spatial2DView(name="depth", origin=f"/{IMAGE}", contents=["+ $origin/depth"]),
        rrb.Spatial2DView(
            name="masks (truth, segmentation)",
            origin=f"/{IMAGE}",
            contents=["+ $origin/rgb", "+ $origin/mask", "+ $origin/segmentation"],
        ),
    ]


def scan_blueprint(framing: Framing):
    """The scene in 3D beside the camera's images, on the ``frame`` timeline."""
    return _panels(
        rrb.Horizontal(
            _scene_3d(framing.scene_eye, name="scene", contents=["+ /world/**", *HIDDEN]),
            rrb.Tabs(*_camera_views([])),
            column_shares=[3, 2],
        )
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
    framing: Framing,
    estimators: list[str],
    image_estimators: list[str],
    strategies: list[str],
    *,
    active: tuple[str | int, str | int] = (0, 0),
):
    """The 3D scene (the truth and each multi-view estimate) and the time series on the left; on
    the right the camera (RGB with every estimate's outline, depth, masks, the image estimators'
    matches) and one tab per estimator (in 3D all its estimates, its per-view candidates, its
    fusion strategies' votes and particles, beside the table of its estimates), the results
    table and the log. Opens on the ``frame`` timeline. ``active``: the open tab of the camera
    tabs and of the estimator tabs. The 3D views open framed by ``framing``."""
    per_estimator = [
        rrb.Horizontal(
            _scene_3d(
                framing.object_eye,
                name=name,
                contents=[
                    "+ /world/objects/**",
                    "+ /world/reconstruction/model",
                    f"+ /world/estimates/{name}/**",
                    f"+ /world/labels/{name}/**",
                    f"+ /world/views/{name}/**",
                    f"+ /world/fusion/{name}/**",
                ],
            ),
            rrb.TextDocumentView(name=f"{name}: estimates", origin=f"/estimates/{name}"),
            column_shares=[3, 2],
            name=name,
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
        framing.scene_eye,
        name="scene: truth and the multi-view estimates (green: success, red: failure)",
        contents=[
            "+ /world/**",
            *HIDDEN,
            "- /world/views/**",
            "- /world/fusion/**",
            "- /world/estimates/**",
            "- /world/labels/**",
            f"- /{IMAGE}/overlay/**",  # the image's 2D boxes and outlines, tiny in the frustum
            *[f"+ /world/estimates/{n}/{part}/**" for n in estimators for part in ("multi", "multi_rival")],
            "+ /world/labels/scene/**",
        ],
    )
    return _panels(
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
        )
    )
