"""The per-block Gabor sums of the thesis-literal mode equal filtering each block on its own."""

import cv2
import numpy as np
import pytest

from perception.gabor import GaborConfig, complex_kernels, separate_block_amplitudes


@pytest.mark.parametrize("shape,grid", [((120, 120), (12, 12)), ((120, 213), (12, 12)), ((90, 130), (7, 9))])
def test_separate_block_amplitudes_equal_one_filter2d_per_block(shape, grid):
    """The reference is the seed's loop: cut the block out, cv2.filter2D it (default border, so
    nothing from a neighbour) with each kernel's even and odd part, average |response|."""
    config = GaborConfig()
    grey = np.random.default_rng(4).uniform(0, 255, shape).astype(np.float32)
    row_edges = np.round(np.arange(grid[0]) * shape[0] / grid[0]).astype(np.intp)
    col_edges = np.round(np.arange(grid[1]) * shape[1] / grid[1]).astype(np.intp)
    got = separate_block_amplitudes(grey, config, config.scale, row_edges, col_edges)
    kernels = complex_kernels(config, config.scale)
    rows_end, cols_end = np.append(row_edges, shape[0]), np.append(col_edges, shape[1])
    for r in range(grid[0]):
        for c in range(grid[1]):
            block = np.ascontiguousarray(grey[rows_end[r] : rows_end[r + 1], cols_end[c] : cols_end[c + 1]])
            for i, kernel in enumerate(kernels):
                even = cv2.filter2D(block, -1, np.ascontiguousarray(kernel.real))
                odd = cv2.filter2D(block, -1, np.ascontiguousarray(kernel.imag))
                assert got[r, c, i] == pytest.approx(float(np.hypot(even, odd).mean()), rel=1e-4)
