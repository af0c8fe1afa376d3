"""The depth noise model against its sources, measured on synthetic planes."""

import dataclasses

import numpy as np
import pytest

from scanbot.config import CameraSpec, DepthNoiseSpec, RgbNoiseSpec
from scanbot.geometry.camera import Intrinsics
from scanbot.sim.noise import (
    apply_depth_noise,
    apply_rgb_noise,
    incidence_angle_rad,
    nguyen_axial_sigma_m,
    nguyen_lateral_sigma_px,
    standard_normal_fast,
    uniform_u16,
)

INTR = Intrinsics(width=160, height=120, fx=142.575, fy=142.575, cx=79.5, cy=59.5)
OFF = DepthNoiseSpec(
    axial=False, lateral=False, quantization=False, edge_dropout=False, grazing_dropout=False
)


def tilted_plane_depth(z0: float, tilt_rad: float) -> np.ndarray:
    """z-depth of the plane through (0, 0, z0) whose normal is tilted by tilt_rad about the camera x axis."""
    n = np.array([0.0, np.sin(tilt_rad), -np.cos(tilt_rad)])
    u, v = np.meshgrid(np.arange(INTR.width), np.arange(INTR.height))
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones(u.shape)], axis=-1)
    # points z * ray with n . (z ray - p0) = 0
    return (n @ np.array([0, 0, z0]) / (rays @ n)).astype(np.float32)


# Nguyen et al. 2012, eq. (4) at normal incidence, worked by hand from the published coefficients
# (sigma_z = 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2): 0.6 m -> 1.2 + 1.9 * 0.04; 1.0 m -> 1.2 + 1.9 * 0.36;
# 1.2 m -> 1.2 + 1.9 * 0.64 (mm). Independent of the project's formula.
NGUYEN_SIGMA_MM = {0.6: 1.276, 1.0: 1.884, 1.2: 2.416}


@pytest.mark.parametrize("z0", sorted(NGUYEN_SIGMA_MM))
def test_axial_sigma_matches_nguyens_published_values(z0):
    # the simulator's noise, measured, against the published figure: 96 000 samples give the
    # standard deviation to about 0.5 %, so 3 % separates the model from a wrong exponent
    spec = dataclasses.replace(OFF, axial=True)
    depth = np.full((INTR.height, INTR.width), z0, np.float32)
    rng = np.random.default_rng(0)
    residuals = np.concatenate(
        [
            (apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=rng) - z0).ravel()
            for _ in range(5)
        ]
    )
    expected = NGUYEN_SIGMA_MM[z0] / 1000
    assert abs(residuals.std() / expected - 1) < 0.03
    assert abs(residuals.mean()) < 0.02 * expected
    assert float(nguyen_axial_sigma_m(z0)) == pytest.approx(expected, rel=1e-5)


def test_axial_sigma_grows_with_incidence_angle():
    spec = dataclasses.replace(OFF, axial=True)
    rng = np.random.default_rng(1)
    flat = tilted_plane_depth(0.8, 0.0)
    tilted = tilted_plane_depth(0.8, np.radians(70))
    theta = incidence_angle_rad(tilted, INTR)
    centre = (slice(50, 70), slice(70, 90))
    res_flat = apply_depth_noise(flat, intr=INTR, camera=CameraSpec(), spec=spec, rng=rng) - flat
    res_tilt = apply_depth_noise(tilted, intr=INTR, camera=CameraSpec(), spec=spec, rng=rng) - tilted
    expected_tilt = nguyen_axial_sigma_m(tilted[centre], theta[centre]).mean()
    assert res_tilt[centre].std() > 1.5 * res_flat[centre].std()
    assert abs(res_tilt[centre].std() / expected_tilt - 1) < 0.2


def test_incidence_angle_of_known_planes():
    for tilt_deg in (0.0, 30.0, 60.0):
        depth = tilted_plane_depth(1.0, np.radians(tilt_deg))
        theta = incidence_angle_rad(depth, INTR)
        # the centre ray is the optical axis, so there the incidence equals the tilt
        assert np.degrees(theta[60, 80]) == pytest.approx(tilt_deg, abs=0.5)


def test_disparity_quantization_steps():
    spec = dataclasses.replace(OFF, quantization=True)
    z = np.linspace(0.5, 2.0, INTR.width * INTR.height, dtype=np.float32).reshape(INTR.height, INTR.width)
    out = apply_depth_noise(z, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(0))
    fb = INTR.fx * spec.baseline_m
    disparity = fb / out
    assert np.allclose(disparity / spec.subpixel, np.round(disparity / spec.subpixel), atol=1e-3)
    step = z**2 / fb * spec.subpixel  # the depth step at z (first order; 1/d is convex, hence 5 %)
    assert np.all(np.abs(out - z) <= step / 2 * 1.05 + 1e-6)


def test_range_limits_and_dropouts():
    cam = CameraSpec(min_range_m=0.5, max_range_m=1.5)
    depth = np.full((INTR.height, INTR.width), 1.0, np.float32)
    depth[:, :40] = 0.3  # closer than min range
    depth[:, 120:] = 2.0  # farther than max range
    out = apply_depth_noise(
        depth,
        intr=INTR,
        camera=cam,
        spec=dataclasses.replace(OFF, edge_dropout=True),
        rng=np.random.default_rng(0),
    )
    assert np.all(out[:, :40] == 0) and np.all(out[:, 120:] == 0)
    assert np.all(out[:, 41:119] == 1.0)
    assert np.all(out[:, 40] == 0) and np.all(out[:, 119] == 0)  # pixels at the depth jumps are lost
    grazing = tilted_plane_depth(1.0, np.radians(85))
    out = apply_depth_noise(
        grazing,
        intr=INTR,
        camera=CameraSpec(),
        spec=dataclasses.replace(OFF, grazing_dropout=True),
        rng=np.random.default_rng(0),
    )
    assert (out[50:70, 70:90] == 0).all()


def test_lateral_noise_moves_edges_not_flat_interior():
    spec = dataclasses.replace(OFF, lateral=True)
    depth = np.full((INTR.height, INTR.width), 1.0, np.float32)
    depth[:, 80:] = 1.3
    out = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(0))
    assert np.all(out[:, 10:70] == 1.0) and np.all(out[:, 90:150] == np.float32(1.3))
    assert (out[:, 79:81] != depth[:, 79:81]).any()


def test_noise_is_seeded():
    spec = DepthNoiseSpec()
    depth = tilted_plane_depth(0.9, 0.3)
    a = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(5))
    b = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(5))
    c = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(6))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_fast_normal_sampler_moments():
    x = standard_normal_fast(np.random.default_rng(0), (1_000_000,))
    assert abs(x.mean()) < 0.005 and abs(x.std() - 1) < 0.005


@pytest.mark.parametrize("shape", [(120, 160, 3), (120, 160), (7,), (3, 5), (2, 3)])
@pytest.mark.parametrize("held_half", [False, True])
def test_uniform_u16_is_rng_integers_draw_for_draw_and_state_for_state(shape, held_half):
    """The raw-bits shortcut (a multiple of four draws, no 32-bit half held over) and its fallback
    both give numpy's own full-range uint16 draws and leave the generator where numpy leaves it."""
    ours, numpys = np.random.default_rng(11), np.random.default_rng(11)
    for rng in (ours, numpys):
        rng.integers(0, 65536, size=8, dtype=np.uint16)
        if held_half:  # a float32 draw takes one 32-bit half of a 64-bit output, holding the other
            rng.random(1, dtype=np.float32)
    assert ours.bit_generator.state["has_uint32"] == held_half
    for _ in range(2):  # and again from the state each leaves
        a = uniform_u16(ours, shape)
        b = numpys.integers(0, 65536, size=shape, dtype=np.uint16)
        assert a.dtype == np.uint16 and a.shape == shape
        assert np.array_equal(a, b)
        assert live_state(ours) == live_state(numpys)
    assert np.array_equal(ours.random(3, dtype=np.float32), numpys.random(3, dtype=np.float32))
    assert np.array_equal(ours.random(5), numpys.random(5))


def live_state(rng: np.random.Generator) -> tuple:
    """What a PCG64's later draws depend on: ``uinteger``, the held 32-bit half, is read only while
    ``has_uint32`` is set (numpy leaves a spent one behind)."""
    s = rng.bit_generator.state
    return s["state"]["state"], s["state"]["inc"], s["has_uint32"], s["uinteger"] if s["has_uint32"] else None


def test_rgb_noise_sigma_and_switch():
    rgb = np.full((120, 160, 3), 128, np.uint8)
    noisy = apply_rgb_noise(rgb, spec=RgbNoiseSpec(sigma=3.0), rng=np.random.default_rng(0))
    assert noisy.dtype == np.uint8
    assert abs((noisy.astype(float) - 128).std() - 3.0) < 0.1
    assert apply_rgb_noise(rgb, spec=RgbNoiseSpec(enabled=False), rng=np.random.default_rng(0)) is rgb


def doubly_tilted_plane(z0: float, tilt_rad: float, azimuth_rad: float):
    """Depth of a plane through (0, 0, z0) with its normal tilted by tilt_rad towards the image
    direction azimuth_rad (so depth changes along u and v), and its true incidence angle per pixel."""
    n = np.array(
        [np.sin(tilt_rad) * np.cos(azimuth_rad), np.sin(tilt_rad) * np.sin(azimuth_rad), -np.cos(tilt_rad)]
    )
    u, v = np.meshgrid(np.arange(INTR.width), np.arange(INTR.height))
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones(u.shape)], axis=-1)
    depth = (n @ np.array([0, 0, z0]) / (rays @ n)).astype(np.float32)
    return depth, np.arccos(np.abs(rays @ n) / np.linalg.norm(rays, axis=-1))


def test_incidence_angle_of_every_pixel_of_a_plane_tilted_along_both_image_axes():
    depth, true = doubly_tilted_plane(1.0, 0.6, 0.7)
    theta = incidence_angle_rad(depth, INTR)
    assert theta.dtype == np.float32
    err_deg = np.degrees(np.abs(theta - true))
    # central differences of a plane's depth: second order, far below a hundredth of a degree
    assert err_deg[1:-1, 1:-1].max() < 0.01
    # the border takes its neighbour's gradient, one pixel in (0.1-0.2 degrees off here)
    assert err_deg.max() < 0.25


def test_pixels_without_depth_have_grazing_incidence_and_raise_no_warning():
    import warnings

    depth, _ = doubly_tilted_plane(1.0, 0.3, 0.2)
    depth[30:50, 40:90] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 0 / 0 where there is no depth must stay silent
        theta = incidence_angle_rad(depth, INTR)
    assert np.all(theta[30:50, 40:90] == np.float32(np.pi / 2))
    _, true = doubly_tilted_plane(1.0, 0.3, 0.2)
    assert np.degrees(np.abs(theta - true)[60:, 1:-1]).max() < 0.01  # away from the hole: unchanged


def test_every_noise_source_keeps_float32_and_pixels_without_depth_empty():
    depth, _ = doubly_tilted_plane(0.9, 0.4, 1.0)
    depth[:60] = 0.0
    out = apply_depth_noise(
        depth, intr=INTR, camera=CameraSpec(), spec=DepthNoiseSpec(), rng=np.random.default_rng(1)
    )
    # lateral jitter may reach in from the surface (up to ~4 px sigma where the incidence is grazing)
    assert out.dtype == np.float32 and np.all(out[:35] == 0.0) and (out[70:] > 0).mean() > 0.9
    assert nguyen_axial_sigma_m(np.array([0.6, 1.0]), np.array([0.0, 0.5])).dtype == np.float32
    assert nguyen_lateral_sigma_px(np.array([0.0, 0.5])).dtype == np.float32


def test_axial_scale_multiplies_the_sigma_and_zero_means_off():
    depth = np.full((INTR.height, INTR.width), 1.0, np.float32)
    only_axial = dataclasses.replace(OFF, axial=True)

    def residual_std(scale: float) -> float:
        spec = dataclasses.replace(only_axial, axial_scale=scale)
        out = apply_depth_noise(
            depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(2)
        )
        return float((out - depth).std())

    # the same draws scaled: exactly twice the spread
    assert residual_std(2.0) == pytest.approx(2 * residual_std(1.0), rel=1e-5)
    # scale 0 draws nothing: the output and the generator's state equal axial noise off
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    a = apply_depth_noise(
        depth,
        intr=INTR,
        camera=CameraSpec(),
        spec=dataclasses.replace(only_axial, axial_scale=0.0),
        rng=rng_a,
    )
    b = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=OFF, rng=rng_b)
    assert np.array_equal(a, b) and rng_a.random() == rng_b.random()


def test_float64_depth_comes_back_float32_and_empty_pixels_stay_empty_at_zero_min_range():
    depth = np.full((INTR.height, INTR.width), 1.0)  # float64 in
    depth[:, :30] = 0.0
    near = CameraSpec(min_range_m=0.0)  # the range check then keeps anything above 0
    spec = dataclasses.replace(OFF, axial=True, quantization=True)
    out = apply_depth_noise(depth, intr=INTR, camera=near, spec=spec, rng=np.random.default_rng(8))
    assert out.dtype == np.float32
    assert np.all(out[:, :30] == 0.0) and np.all(out[:, 31:] > 0.9)


def test_random_dropout_drops_its_share_beside_the_edge_dropout():
    depth = np.full((INTR.height, INTR.width), 1.0, np.float32)
    depth[:, 80:] = 1.3  # a jump: edge dropout takes the columns beside it
    spec = dataclasses.replace(OFF, edge_dropout=True, random_dropout=0.2)
    out = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(9))
    assert np.all(out[:, 79:81] == 0)  # the edge stays dropped
    flat = out[:, 10:70]
    assert abs((flat == 0).mean() - 0.2) < 0.02  # 7200 pixels: 4.7 sigma of a binomial share


def test_the_working_range_keeps_its_edges():
    # 0.5 m and 3.5 m are exact in float32: on the limits a pixel is kept
    depth = np.full((INTR.height, INTR.width), 0.5, np.float32)
    depth[:, 80:] = 3.5
    cam = CameraSpec(min_range_m=0.5, max_range_m=3.5)
    out = apply_depth_noise(depth, intr=INTR, camera=cam, spec=OFF, rng=np.random.default_rng(0))
    assert np.array_equal(out, depth)


def test_grazing_incidence_is_capped_at_89_degrees():
    at_89 = nguyen_axial_sigma_m(np.array([1.0]), np.radians(89.0))
    assert np.isfinite(nguyen_axial_sigma_m(np.array([1.0]), np.pi / 2)).all()
    assert nguyen_axial_sigma_m(np.array([1.0]), np.pi / 2) == pytest.approx(at_89)
    assert nguyen_lateral_sigma_px(np.array([np.pi / 2])) == pytest.approx(
        nguyen_lateral_sigma_px(np.radians(89.0))
    )


def test_rgb_noise_below_one_level_still_applies_and_stays_uint8():
    rgb = np.full((120, 160, 3), 100, np.uint8)
    out = apply_rgb_noise(rgb, spec=RgbNoiseSpec(sigma=0.6), rng=np.random.default_rng(3))
    assert out.dtype == np.uint8 and out.shape == rgb.shape
    # sigma 0.6: a draw rounds away from 0 when |n| > 0.5, i.e. for 40 % of the values
    assert 0.35 < (out != 100).mean() < 0.45
    bright = apply_rgb_noise(
        np.full((60, 80, 3), 254, np.uint8), spec=RgbNoiseSpec(sigma=5.0), rng=np.random.default_rng(4)
    )
    assert bright.dtype == np.uint8 and bright.max() == 255  # saturates, does not wrap


@pytest.mark.parametrize("source", ["axial", "edge_dropout", "grazing_dropout"])
def test_each_noise_source_alone_keeps_pixels_without_depth_at_zero(source):
    # without the disparity quantization (which maps every non-positive depth to 0) and with the
    # working range open down to 0, only the source itself can leave a hole unempty (lateral
    # jitter does so by design: it samples the surface beside the hole)
    depth = np.full((INTR.height, INTR.width), 1.0, np.float32)
    depth[:, :30] = 0.0
    spec = dataclasses.replace(OFF, **{source: True})
    out = apply_depth_noise(
        depth, intr=INTR, camera=CameraSpec(min_range_m=0.0), spec=spec, rng=np.random.default_rng(8)
    )
    assert np.all(out[:, :30] == 0.0) and np.all(out[:, 31:] > 0.9), source


def test_quantization_keeps_depths_whose_disparity_is_below_one_pixel():
    # a 5 mm baseline: f b = 0.71 px m, so at 1 m the disparity is 0.71 px, quantized to 0.75
    depth = np.full((INTR.height, INTR.width), 1.0, np.float32)
    spec = dataclasses.replace(OFF, quantization=True, baseline_m=0.005)
    out = apply_depth_noise(depth, intr=INTR, camera=CameraSpec(), spec=spec, rng=np.random.default_rng(0))
    fb = np.float32(INTR.fx * 0.005)
    expected = fb / (np.rint(fb / np.float32(1.0) / np.float32(0.125)) * np.float32(0.125))
    assert fb < 1.0 and np.allclose(out, expected, rtol=1e-6) and abs(float(expected) - 1.0) > 0.01
