"""The seed's operation-point rule, on its own so it can be tested exhaustively.

Rule (thesis, Sec. III-A): candidates are the 8 blocks around the centre block (the most wrinkled
one); those on the inner side — negative dot product between a = CoM→centre block and the
centre→candidate vector — are dropped; the lowest-magnitude survivor is the operation block.

Defined here beyond the thesis:
- image border: neighbours outside the grid are not candidates;
- off the cloth: a candidate must be at least `min_cloth_fraction` cloth, since a push that
  starts on the bare table moves nothing;
- near-ties: magnitudes within `tie_tolerance` of the lowest count as equal, and the one most
  aligned with `a` wins (then row-major order), so the choice does not flip on 1 % of noise
  between two mirror-image neighbours;
- no candidate left: `None`; the caller then operates on the centre block itself.
"""

from __future__ import annotations

import numpy as np

NEIGHBOUR_OFFSETS: tuple[tuple[int, int], ...] = tuple(
    (dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)
)


def choose_operation_block(
    magnitude: np.ndarray,
    center: tuple[int, int],
    outward: tuple[float, float],
    block_size: tuple[float, float],
    cloth_fraction: np.ndarray,
    min_cloth_fraction: float = 0.5,
    tie_tolerance: float = 0.0,
) -> tuple[int, int] | None:
    """Operation block (row, col) by the rule above, or None when no candidate is left.

    `outward` is a = block-centre − CoM in pixels (u, v); `block_size` is (height, width) in
    pixels, so the centre→candidate vector of offset (dr, dc) is (dc·width, dr·height).
    """
    rows, cols = magnitude.shape
    row, col = center
    block_h, block_w = block_size
    candidates: list[tuple[float, float, int, int]] = []
    for dr, dc in NEIGHBOUR_OFFSETS:
        r, c = row + dr, col + dc
        if not (0 <= r < rows and 0 <= c < cols):
            continue
        alignment = outward[0] * dc * block_w + outward[1] * dr * block_h
        if alignment >= 0 and cloth_fraction[r, c] >= min_cloth_fraction:
            candidates.append((float(magnitude[r, c]), alignment, r, c))
    if not candidates:
        return None
    lowest = min(m for m, *_ in candidates)
    near = [(-alignment, r, c) for m, alignment, r, c in candidates if m <= lowest + tie_tolerance]
    _, r, c = min(near)
    return r, c
