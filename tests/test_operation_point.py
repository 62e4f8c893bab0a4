import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from perception.mword import block_directions
from perception.operation_point import NEIGHBOUR_OFFSETS, choose_operation_block

grids = st.tuples(st.integers(3, 14), st.integers(3, 14))


@st.composite
def scenes(draw):
    rows, cols = draw(grids)
    magnitude = draw(arrays(np.float64, (rows, cols), elements=st.floats(0, 100, allow_nan=False)))
    fraction = draw(arrays(np.float64, (rows, cols), elements=st.sampled_from([0.0, 0.3, 0.5, 1.0])))
    center = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    outward = (draw(st.floats(-300, 300)), draw(st.floats(-300, 300)))
    block = (draw(st.floats(5, 80)), draw(st.floats(5, 80)))
    tolerance = draw(st.sampled_from([0.0, 0.5, 5.0]))
    return magnitude, center, outward, block, fraction, tolerance


def candidates(magnitude, center, outward, block, fraction, tolerance=0.0):
    rows, cols = magnitude.shape
    for dr, dc in NEIGHBOUR_OFFSETS:
        r, c = center[0] + dr, center[1] + dc
        if 0 <= r < rows and 0 <= c < cols and outward[0] * dc * block[1] + outward[1] * dr * block[0] >= 0:
            if fraction[r, c] >= 0.5:
                yield r, c


@settings(max_examples=300, deadline=None)
@given(scenes())
def test_operation_block_is_the_lowest_outer_on_cloth_neighbour(scene):
    magnitude, center, outward, block, fraction, tolerance = scene
    chosen = choose_operation_block(magnitude, center, outward, block, fraction, 0.5, tolerance)
    allowed = list(candidates(*scene))
    if not allowed:
        assert chosen is None
        return
    assert chosen in allowed
    lowest = min(magnitude[rc] for rc in allowed)
    assert magnitude[chosen] <= lowest + tolerance

    def alignment(rc):
        return outward[0] * (rc[1] - center[1]) * block[1] + outward[1] * (rc[0] - center[0]) * block[0]

    near = [rc for rc in allowed if magnitude[rc] <= lowest + tolerance]
    assert alignment(chosen) == max(alignment(rc) for rc in near)
    if tolerance == 0:
        assert magnitude[chosen] == lowest


def test_border_neighbours_outside_the_grid_are_not_candidates():
    magnitude = np.ones((5, 5))
    magnitude[0, 1] = 0.0
    # centre block in the top-right corner, outward = up-right: every outer neighbour is off-grid
    # except the ones along the edges that point sideways (dot product 0 is kept).
    chosen = choose_operation_block(magnitude, (0, 4), (10.0, -10.0), (10, 10), np.ones((5, 5)))
    assert chosen is None
    chosen = choose_operation_block(magnitude, (0, 2), (0.0, -10.0), (10, 10), np.ones((5, 5)))
    assert chosen == (0, 1)  # sideways neighbours (dot 0) survive; the lowest one wins


def test_near_ties_are_broken_by_outward_alignment():
    magnitude = np.ones((3, 3))
    magnitude[0, 2], magnitude[2, 2] = 0.50, 0.51
    outward = (1.0, 0.2)  # (2, 2) is the more outward of the two
    assert choose_operation_block(magnitude, (1, 1), outward, (10, 10), np.ones((3, 3))) == (0, 2)
    assert choose_operation_block(
        magnitude, (1, 1), outward, (10, 10), np.ones((3, 3)), tie_tolerance=0.02
    ) == (2, 2)


def test_ties_prefer_the_most_outward_neighbour():
    magnitude = np.zeros((3, 3))
    chosen = choose_operation_block(magnitude, (1, 1), (1.0, 0.0), (10, 10), np.ones((3, 3)))
    assert chosen in {(0, 2), (1, 2), (2, 2)}
    chosen = choose_operation_block(magnitude, (1, 1), (1.0, 0.2), (10, 10), np.ones((3, 3)))
    assert chosen == (2, 2)


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, (4, 5, 6), elements=st.floats(0, 10, allow_nan=False)),
    st.tuples(st.floats(0, 500), st.floats(0, 400)),
)
def test_every_block_direction_points_away_from_the_com(strengths, com):
    centers_v, centers_u = np.mgrid[0:4, 0:5].astype(float) * 100 + 50
    thetas = np.arange(6) * np.pi / 6
    magnitude, direction = block_directions(strengths, thetas, centers_u, centers_v, com)
    outward = np.stack([centers_u - com[0], centers_v - com[1]], -1)
    assert np.all(np.sum(direction * outward, -1) >= 0)
    nonzero = magnitude > 0
    assert np.allclose(np.linalg.norm(direction[nonzero], axis=-1), 1)
    assert np.all(direction[~nonzero] == 0)
    # the direction is ±(cos θ, sin θ) of the strongest orientation
    best = thetas[np.argmax(strengths, -1)]
    cross = direction[..., 0] * np.sin(best) - direction[..., 1] * np.cos(best)
    assert np.allclose(cross[nonzero], 0, atol=1e-9)
