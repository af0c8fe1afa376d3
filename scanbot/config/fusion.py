"""Specs of the fusion strategies (``fusion.<strategy>``): how per-view pose estimates become one.
The strategies live in scanbot/fusion/; each names its spec class here."""

from __future__ import annotations

from dataclasses import dataclass

from scanbot.config.schema import SpecError, at_least, param, positive, within

FUSION_SPECS: dict[str, type] = {}  # name -> spec class; the scenario's 'fusion' section


def register_spec(name: str, spec_cls: type) -> type:
    """Give strategy ``name`` its scenario section ``fusion.<name>``."""
    FUSION_SPECS[name] = spec_cls
    return spec_cls


@dataclass(frozen=True)
class RansacSpec:
    """RANSAC on SE(3) (paper §2.2): inlier thresholds by eq. (1) and eq. (3)."""

    translation_threshold_m: float = param(0.01, positive)
    rotation_threshold_deg: float = param(
        15.0, within(0, 180, open_lo=True)
    )  # about twice LINE-2D's template spacing
    min_inliers: int = param(3, at_least(1))  # capped at the number of views with estimates


@dataclass(frozen=True)
class MPAPESpec:
    """mPAPE combination integration (paper 000): the scan cut into ``views`` groups of frames,
    each keeping its ``top_k`` estimates; one standard deviation of a score-1 estimate is
    ``sigma_translation_m`` and ``sigma_rotation_deg``."""

    views: int = param(6, within(1, 10))  # (top_k + 1)^views combinations are enumerated
    top_k: int = param(3, within(1, 8))
    sigma_translation_m: float = param(0.005, positive)
    sigma_rotation_deg: float = param(5.0, positive)


@dataclass(frozen=True)
class ParticleSpec:
    """Particle-filter evidence fusion (papers 003, 004)."""

    particles: int = param(300, at_least(2))
    from_observations: int = param(60, at_least(0))  # drawn fresh from each frame's observations
    diffusion_m: float = param(0.001, positive)
    diffusion_deg: float = param(0.5, positive)
    observation_sigma_m: float = param(0.005, positive)
    # converged: the resampled particles' spread below both. With the defaults above the spread
    # settles near 2.5 mm / 1.7 deg (1 mm of diffusion per frame against a 5 mm observation sigma)
    converged_m: float = param(0.003, positive)
    converged_deg: float = param(2.0, positive)

    def check(self) -> None:
        if self.from_observations >= self.particles:
            raise SpecError(
                "from_observations",
                f"({self.from_observations}) must be below 'particles' ({self.particles})",
            )


@dataclass(frozen=True)
class HMMSpec:
    """HMM over viewpoint sectors (paper 002): azimuth x elevation bins of the camera position."""

    azimuth_bins: int = param(8, at_least(1))
    elevation_bins: int = param(3, at_least(1))


register_spec("ransac", RansacSpec)
register_spec("mpape", MPAPESpec)
register_spec("particle", ParticleSpec)
register_spec("hmm", HMMSpec)
register_spec("mhmm", HMMSpec)
