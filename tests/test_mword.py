import json

import numpy as np
import pytest

from perception import GaborConfig, MwordConfig, PerceptionError, StretchConfig, analyze
from perception.errors import ConfigError
from perception.mword import ranked_proposals
from perception.synthetic import RIDGE_CASES, RidgePatch, SyntheticCloth, render


def angle_between(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    cosine = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(cosine, -1, 1))))


def block_of(point, image_size=(720, 720), grid=(12, 12)):
    return int(point[1] // (image_size[0] / grid[0])), int(point[0] // (image_size[1] / grid[1]))


@pytest.mark.parametrize("orientations", [8, 12])
@pytest.mark.parametrize("center,angle", RIDGE_CASES)
def test_the_ridge_patch_is_chosen_with_its_outward_normal(center, angle, orientations):
    image = render(SyntheticCloth(patches=(RidgePatch(center=center, angle_deg=angle),), seed=3))
    result = analyze(image, MwordConfig(gabor=GaborConfig(orientations=orientations)))
    assert result.center_block == block_of(center)
    normal = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    outward = np.subtract(result.block_center(*result.center_block), result.com)
    if np.dot(normal, outward) < 0:
        normal = -normal
    assert angle_between(result.stretch_direction, normal) <= 360 / (2 * orientations)
    assert np.dot(result.stretch_direction, outward) >= 0
    assert np.linalg.norm(result.stretch_direction) == pytest.approx(1.0)


def test_the_stronger_of_two_patches_wins():
    spec = SyntheticCloth(
        patches=(RidgePatch((450, 270), 30, amplitude=0.15), RidgePatch((270, 450), 100, amplitude=0.4))
    )
    assert analyze(render(spec)).center_block == block_of((270, 450))


def test_flat_cloth_and_its_outline_score_near_zero():
    ridge = analyze(render(SyntheticCloth(patches=(RidgePatch((450, 270), 30),))))
    for box in [(120, 120, 600, 600), (0, 200, 500, 720), (60, 60, 700, 400)]:
        flat = analyze(render(SyntheticCloth(cloth_box=box, noise=3.0)))
        assert flat.magnitude.max() < 0.02 * ridge.magnitude.max()


def test_blocks_off_the_cloth_have_zero_magnitude_and_direction():
    result = analyze(render(SyntheticCloth(patches=(RidgePatch((450, 270), 30),))))
    off = result.cloth_fraction == 0
    assert off.any()
    assert np.all(result.magnitude[off] == 0)
    assert np.all(result.direction[off] == 0)


def test_operation_point_is_an_outer_neighbour_of_the_centre_block():
    result = analyze(render(SyntheticCloth(patches=(RidgePatch((450, 270), 30),))))
    assert result.operation_rule == "neighbour"
    (r, c), (r0, c0) = result.operation_block, result.center_block
    assert max(abs(r - r0), abs(c - c0)) == 1
    assert result.operation_point == result.block_center(r, c)
    outward = np.subtract(result.block_center(r0, c0), result.com)
    assert np.dot(outward, np.subtract(result.block_center(r, c), result.block_center(r0, c0))) >= 0


def test_stretch_distance_fixed_and_scaled_by_magnitude():
    image = render(SyntheticCloth(patches=(RidgePatch((450, 270), 30),)))
    assert analyze(image, MwordConfig(stretch=StretchConfig(fixed_px=77))).stretch_distance_px == 77
    scaled = MwordConfig(
        stretch=StretchConfig(mode="magnitude", min_px=40, max_px=160, full_scale_magnitude=1e6)
    )
    distance = analyze(image, scaled).stretch_distance_px
    assert 40 < distance < 41
    saturated = MwordConfig(
        stretch=StretchConfig(mode="magnitude", min_px=40, max_px=160, full_scale_magnitude=1)
    )
    assert analyze(image, saturated).stretch_distance_px == 160
    result = analyze(image)
    end = np.add(result.operation_point, np.multiply(result.stretch_direction, result.stretch_distance_px))
    assert result.stretch_end == pytest.approx(tuple(end))


def test_non_square_images_and_other_grids():
    spec = SyntheticCloth(
        size=(480, 800), cloth_box=(150, 60, 650, 420), patches=(RidgePatch((500, 150), 60),)
    )
    result = analyze(render(spec), MwordConfig(grid=(8, 10)))
    assert result.magnitude.shape == (8, 10)
    assert result.center_block == block_of((500, 150), (480, 800), (8, 10))


def test_to_dict_is_json_safe_and_has_the_contract_fields():
    result = analyze(render(SyntheticCloth(patches=(RidgePatch((450, 270), 30),))))
    data = json.loads(json.dumps(result.to_dict()))
    for key in [
        "mask",
        "coverage",
        "com",
        "magnitude",
        "direction",
        "center_block",
        "stretch_direction",
        "operation_point",
        "stretch_distance_px",
    ]:
        assert key in data
    assert np.array(data["mask"]).shape == (720, 720)
    assert np.array(data["direction"]).shape == (12, 12, 2)
    assert "mask" not in result.to_dict(include_mask=False)


def test_config_round_trips_through_a_dict():
    config = MwordConfig(
        grid=(10, 10), gabor=GaborConfig(orientations=12), stretch=StretchConfig(mode="magnitude")
    )
    assert MwordConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ConfigError, match="unknown key grdi at \\$"):
        MwordConfig.from_dict({"grdi": [3, 3]})
    with pytest.raises(ConfigError, match=r"Expected `int`, got `str` - at `\$.grid\[1\]`"):
        MwordConfig.from_dict({"grid": [3, "3"]})
    with pytest.raises(ConfigError, match="orientations must be 2 to 64"):
        MwordConfig.from_dict({"gabor": {"orientations": 20000}})
    with pytest.raises(ConfigError, match="3×3 to 64×64"):
        MwordConfig.from_dict({"grid": [500, 500]})


@pytest.mark.parametrize(
    "image,message",
    [
        (np.zeros((40, 40, 3), np.uint8), "too small"),
        (np.zeros((720, 720, 3), np.float32), "8-bit"),
        (np.zeros((720, 720, 5), np.uint8), "shape"),
        ([[1, 2], [3, 4]], "numpy"),
    ],
)
def test_bad_images_get_a_clear_error(image, message):
    with pytest.raises(PerceptionError, match=message):
        analyze(image)


def test_rgba_images_are_analysed_like_their_bgr():
    import cv2

    image = render(SyntheticCloth(patches=(RidgePatch((450, 270), 30),)))
    rgba = cv2.cvtColor(image, cv2.COLOR_BGR2BGRA)
    assert analyze(rgba).center_block == analyze(image).center_block


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"orientations": 1}, "orientations"),
        ({"sigma": 0}, "positive"),
        ({"min_analysis_wavelength_px": 1}, "alias"),
    ],
)
def test_bad_gabor_parameters_are_refused(kwargs, message):
    with pytest.raises(PerceptionError, match=message):
        GaborConfig(**kwargs)


LITERAL = MwordConfig(mode="thesis-literal")


def test_thesis_literal_blocks_see_only_their_own_pixels():
    """Algorithm 2 filters each block on its own: a ridge patch inside one block changes that
    block's sums and no other's, while the project's whole-frame filter lets it reach the
    neighbours (blocks are 60 px; the ridges are drawn inside block (4, 7) only, 10 px from its
    border)."""
    plain = render(SyntheticCloth(seed=1))
    ridged = plain.copy()
    shade = 1 + 0.35 * np.cos(2 * np.pi * np.arange(430, 470) / 20.0)
    ridged[250:290, 430:470] = (np.asarray(plain[250:290, 430:470], float) * shade[None, :, None]).astype(
        np.uint8
    )
    changed = np.abs(analyze(ridged, LITERAL).magnitude - analyze(plain, LITERAL).magnitude) > 1e-4
    assert changed[4, 7] and np.count_nonzero(changed) == 1
    project = np.abs(analyze(ridged).magnitude - analyze(plain).magnitude) > 1e-4
    assert np.count_nonzero(project) > 1


def test_thesis_literal_counts_the_outline_as_a_wrinkle():
    """No background fill and no eroded mask: on flat cloth the outline (inside blocks 2 and 9)
    is the strongest edge, so an edge block beats every interior one by far, where the project's
    mWORD scores the same block ~0; blocks off the cloth are black and score exactly 0."""
    flat = render(SyntheticCloth(cloth_box=(150, 150, 570, 570), noise=3.0))
    literal, project = analyze(flat, LITERAL), analyze(flat)
    edge, interior = literal.magnitude[2, 6], literal.magnitude[6, 6]
    assert edge > 10 * interior
    assert literal.center_block[0] in (2, 9) or literal.center_block[1] in (2, 9)
    assert project.magnitude[2, 6] < 0.02 * edge
    assert np.all(literal.magnitude[literal.cloth_fraction == 0] == 0)


def test_ranked_proposals_start_with_analyzes_and_go_down_by_magnitude():
    spec = SyntheticCloth(
        patches=(RidgePatch((450, 270), 30, amplitude=0.15), RidgePatch((270, 450), 100, amplitude=0.4))
    )
    config = MwordConfig()
    result = analyze(render(spec), config)
    proposals = list(ranked_proposals(result, config))
    first = proposals[0]
    assert first.center_block == result.center_block and first.operation_block == result.operation_block
    assert first.operation_point == result.operation_point and first.operation_rule == result.operation_rule
    assert first.stretch_direction == result.stretch_direction
    magnitudes = [float(result.magnitude[p.center_block]) for p in proposals]
    assert magnitudes == sorted(magnitudes, reverse=True) and min(magnitudes) > 0
    assert len(proposals) == np.count_nonzero(result.magnitude > 0)


def test_the_mode_is_part_of_the_config_file():
    assert MwordConfig.from_dict({"mode": "thesis-literal"}) == LITERAL
    with pytest.raises(ConfigError, match=r"\$.mode"):
        MwordConfig.from_dict({"mode": "thesis"})
