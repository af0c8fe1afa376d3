"""Specs of the pose estimators (``estimators.<name>``, one section per registered estimator)
and of what the estimation stage runs (``estimation``). The estimator classes live in
scanbot/estimators/; each names its spec class here, so that every default is written once."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.fusion import FUSION_SPECS
from scanbot.config.schema import SpecError, at_least, nonempty, one_of, param, positive, within

ESTIMATOR_SPECS: dict[str, type] = {}  # name -> spec class; the scenario's 'estimators' section


def register_spec(name: str, spec_cls: type) -> type:
    """Give estimator ``name`` its scenario section ``estimators.<name>`` (plugins call this
    through scanbot.estimators.register)."""
    ESTIMATOR_SPECS[name] = spec_cls
    return spec_cls


@dataclass(frozen=True)
class IcpSpec:
    """ICP of the observed cloud onto the model (scanbot/estimators/refine.py): every candidate
    gets a quick coarse-to-fine pass on ``quick_points`` points, the best by fitness a fine
    pass on up to ``fine_points``. Correspondence distances are fractions of the diameter."""

    enabled: bool = True
    coarse_fractions: tuple[float, ...] = param((0.15, 0.03), nonempty, positive)
    fine_fraction: float = param(0.02, positive)
    quick_points: int = param(200, at_least(6))
    quick_iterations: int = param(15, at_least(1))
    fine_points: int = param(2000, at_least(6))
    fine_iterations: int = param(15, at_least(1))
    inlier_ratio: float = param(0.9, within(0.1, 1))  # trimming: the best share of correspondences
    max_normal_angle_deg: float = param(60.0, within(0, 180, open_lo=True))
    # a model whose principal axes are nearly equal (eigenvalue ratio >= this; 1: never) has
    # near-symmetries ICP cannot leave: the winner is tried again turned by each of them
    reseed_ratio_threshold: float = param(0.75, within(0, 1, open_lo=True))


@dataclass(frozen=True)
class PCASpec:
    """PCA with the paper's sign fix (Algorithm 1, Table 1), then ICP (docs/estimators.md)."""

    sign_tolerance: float = param(0.02, within(0, 1))  # |projMax + projMin| / spread counted as equal
    flips: str = param("all", one_of("all", "undetermined", "none"))  # half turns tried beside Table 1
    # eigenvalue ratio from which two PCA axes count as tied (their exchanges become candidates);
    # 1: never. The PVC parts' models have ratios <= 0.52, a 70 x 66 x 62 mm box 0.89-0.92
    axis_ratio_threshold: float = param(0.75, within(0, 1, open_lo=True))
    # re-fits of each candidate to the model part the cameras see at its pose (0: the paper's PCA)
    visible_iterations: int = param(4, at_least(0))
    icp: IcpSpec = IcpSpec()


@dataclass(frozen=True)
class PPFSpec:
    """Point Pair Features (Drost et al. 2010), then ICP of the best clusters."""

    sampling_fraction: float = param(0.05, within(0, 1, open_lo=True))  # distance step, of the diameter
    angle_bins: int = param(30, at_least(2))  # feature angles over [0, pi]
    alpha_bins: int = param(30, at_least(2))  # voting angle over [0, 2 pi)
    reference_stride: int = param(5, at_least(1))  # every n-th scene point is a reference (Drost: 1/5)
    max_entries_per_key: int = param(48, at_least(1))  # frequent features keep an even subset
    cluster_translation_fraction: float = param(0.1, positive)  # of the diameter
    cluster_rotation_deg: float = param(15.0, within(0, 180, open_lo=True))
    refine_clusters: int = param(4, at_least(1))  # the best clusters refined by ICP
    icp: IcpSpec = IcpSpec(coarse_fractions=(0.05,))

    def table_key(self) -> dict:
        """The parameters the model table depends on (changing the others needs no retraining)."""
        return {k: getattr(self, k) for k in ("sampling_fraction", "angle_bins", "max_entries_per_key")}


@dataclass(frozen=True)
class Line2DSpec:
    """LINE-2D templates (views on an icosphere over the upper hemisphere, in-plane turns,
    distances; null distances = the trajectory's stand-off) and matching; its multi-view
    estimate is the RANSAC fusion of the per-frame matches (fusion.ransac)."""

    subdivisions: int = param(2, within(0, 4))
    min_elevation_deg: float = param(20.0, within(-90, 90, open_hi=True))
    inplane_step_deg: float = param(9.0, within(0, 360, open_lo=True))
    distances_m: tuple[float, ...] | None = param(None, nonempty, positive)
    similarity_threshold: float = param(80.0, within(0, 100))  # percent
    # up to this share of a match's features, hidden by something in front, score at least half
    # (estimators/line2d_occlusion.py); 0: OpenCV's score of what each matches
    max_occluded_fraction: float = param(0.0, within(0, 1, open_hi=True))
    matches_per_frame: int = param(1, at_least(1))  # each frame's best match (the paper's)
    icp: IcpSpec = IcpSpec(enabled=False, coarse_fractions=(0.1, 0.03))


register_spec("pca", PCASpec)
register_spec("ppf", PPFSpec)
register_spec("line2d", Line2DSpec)


@dataclass(frozen=True)
class EstimationSpec:
    """What the estimation stage runs: the estimators, the fusion strategies over their per-view
    estimates, the single-view frame, and how the model is sampled for them."""

    estimators: tuple[str, ...] = param(("pca", "ppf", "line2d"), nonempty)
    fusion: tuple[str, ...] = ("ransac", "mpape", "particle", "hmm", "mhmm")
    single_frame: int | None = param(None, at_least(0))  # null = the middle of the estimator's views
    candidates_per_view: int = param(3, at_least(1))  # per-view estimates handed to fusion
    model_spacing_m: float = param(0.0015, positive)  # model surface samples for ICP and PPF
    workers: int = param(2, within(1, 64))  # estimators run side by side on this many threads
    # 1: the point-cloud estimators and the fusions run in a worker process beside the threads
    # (they hold the GIL, so threads cannot run two of them at once); 0: on the threads too
    processes: int = param(1, within(0, 1))

    def check(self) -> None:
        for key, names, known in (
            ("estimators", self.estimators, ESTIMATOR_SPECS),
            ("fusion", self.fusion, FUSION_SPECS),
        ):
            unknown = [n for n in names if n not in known]
            if unknown:
                raise SpecError(
                    key, f"names unknown {key} {', '.join(unknown)}: choose from {', '.join(known)}"
                )
            if len(set(names)) != len(names):
                raise SpecError(key, f"lists a name twice: {list(names)}")
