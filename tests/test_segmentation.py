import cv2
import numpy as np
import pytest

from perception import HsvBounds, NoClothError, PerceptionError, analyze, coverage, segment_cloth
from perception.synthetic import SyntheticCloth, cloth_mask, render


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


@pytest.mark.parametrize("cloth_bgr", [(170, 90, 40), (40, 60, 200), (60, 170, 60)])
def test_auto_segmentation_finds_a_saturated_cloth_on_a_grey_table(cloth_bgr):
    spec = SyntheticCloth(cloth_bgr=cloth_bgr, cloth_box=(100, 150, 500, 620))
    mask = segment_cloth(render(spec))
    assert iou(mask, cloth_mask(spec)) > 0.99
    assert coverage(mask) == pytest.approx(coverage(cloth_mask(spec)), abs=0.005)


def test_largest_component_only_and_holes_filled():
    spec = SyntheticCloth()
    image = render(spec)
    cv2.rectangle(image, (20, 20), (40, 40), (0, 0, 255), -1)  # a red speck on the table
    cv2.circle(image, (360, 360), 25, (120, 120, 120), -1)  # a grey glare hole in the cloth
    mask = segment_cloth(image)
    assert not mask[30, 30]
    assert mask[360, 360]
    assert iou(mask, cloth_mask(spec)) > 0.99


def test_hsv_bounds_with_hue_wrap_segment_a_red_cloth():
    spec = SyntheticCloth(cloth_bgr=(40, 30, 200))
    image = render(spec)
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    hue = int(np.median(hsv[cloth_mask(spec)][:, 0]))
    assert hue in range(170, 180) or hue < 10
    mask = segment_cloth(image, HsvBounds(lo=(170, 100, 50), hi=(10, 255, 255)))
    assert iou(mask, cloth_mask(spec)) > 0.99


def test_no_cloth_and_grey_images_raise_a_clear_error():
    table = np.full((360, 360, 3), 120, np.uint8)
    with pytest.raises(NoClothError, match="no cloth found"):
        analyze(table)
    grey = cv2.cvtColor(render(SyntheticCloth()), cv2.COLOR_BGR2GRAY)
    with pytest.raises(NoClothError, match="HSV bounds"):
        analyze(grey)


def test_all_cloth_close_up_is_full_coverage():
    image = render(SyntheticCloth(cloth_box=(0, 0, 720, 720)))
    result = analyze(image)
    assert result.coverage == 1.0
    assert result.com == pytest.approx((359.5, 359.5))


@pytest.mark.parametrize(
    "lo,hi,message",
    [
        ((0, 0, 0, 0), (1, 1, 1), "three values"),
        ((200, 0, 0), (179, 255, 255), "out of range"),
        ((0, 200, 0), (179, 100, 255), "must not exceed"),
    ],
)
def test_bad_hsv_bounds_are_refused(lo, hi, message):
    with pytest.raises(PerceptionError, match=message):
        HsvBounds(lo, hi)
