"""The oriented Gabor bank of Algorithm 2, evaluated fast.

The seed filters every block with every kernel. Here the whole (downsampled) image is filtered
once per orientation in the frequency domain: one forward DFT, then one complex product and one
inverse DFT per orientation. Each kernel is a quadrature pair (cos and sin phase, i.e. a complex
Gabor), so the response amplitude does not depend on where a ridge falls inside the kernel, and
its DC is removed so flat cloth and smooth shading answer ~0. The kernel spectra are the DFTs of
the same spatial kernels `cv2.getGaborKernel` builds, so the result equals spatial filtering
exactly (the padding is wider than the kernel); only block borders see more context than a
per-block filter would.

Parameters are given in full-image pixels; the image is decimated by the largest whole factor
that keeps the wavelength at or above `min_analysis_wavelength_px` (whole factors keep
INTER_AREA on its fast path), which keeps a 720² frame well under 10 ms.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .errors import PerceptionError

MAX_ORIENTATIONS = 64  # the bank is one inverse DFT per orientation: more only costs time
MAX_KSIZE = 255


@dataclass(frozen=True)
class GaborConfig:
    """Gabor bank parameters in full-resolution pixels (OpenCV's names and meaning).

    The defaults are tuned for a 720² top-down view of a 40 cm cloth (~1 px/mm): wrinkles there are
    2–4 cm across. OpenCV's sample values (ksize 31, σ 4, λ 10) answer to texture-scale ripples and
    made mWORD's pushes raise coverage in 6 of 8 simulated easy tasks against 7 of 8 with these,
    with a third less mean gain.
    """

    orientations: int = 8
    ksize: int = 41
    sigma: float = 8.0
    wavelength: float = 20.0
    gamma: float = 0.5
    min_analysis_wavelength_px: float = 3.0

    def __post_init__(self) -> None:
        if not 2 <= self.orientations <= MAX_ORIENTATIONS:
            raise PerceptionError(
                f"Gabor orientations must be 2 to {MAX_ORIENTATIONS} (8–16 is usual), got {self.orientations}"
            )
        if not 3 <= self.ksize <= MAX_KSIZE:
            raise PerceptionError(f"Gabor ksize must be 3 to {MAX_KSIZE} pixels, got {self.ksize}")
        if self.sigma <= 0 or self.wavelength <= 0 or self.gamma <= 0:
            raise PerceptionError(
                f"Gabor sigma, wavelength and gamma must be positive, got "
                f"sigma={self.sigma} wavelength={self.wavelength} gamma={self.gamma}"
            )
        if self.min_analysis_wavelength_px < 2.5:
            raise PerceptionError(
                f"min_analysis_wavelength_px={self.min_analysis_wavelength_px} is below 2.5 px: "
                "the wavelength would alias after downsampling"
            )

    @property
    def decimation(self) -> int:
        """Whole factor the image is shrunk by before filtering (1 = full resolution)."""
        return max(1, int(self.wavelength // self.min_analysis_wavelength_px))

    @property
    def scale(self) -> float:
        return 1.0 / self.decimation

    def thetas(self) -> np.ndarray:
        """θ_i = i·π/n; θ is the normal to the stripes a kernel answers to."""
        return np.arange(self.orientations) * (np.pi / self.orientations)


def _odd(value: float) -> int:
    size = max(3, int(round(value)))
    return size if size % 2 else size + 1


def complex_kernels(config: GaborConfig, scale: float) -> np.ndarray:
    """(n, k, k) complex64 quadrature kernels at `scale`, unit gain for a matched sinusoid.

    The real part is cv2.getGaborKernel with ψ=0 minus its DC (removed in the shape of the
    envelope, as for a Morlet wavelet); the imaginary part is the ψ=π/2 kernel, odd and
    DC-free already. Dividing by half the envelope's sum makes |response| equal the amplitude
    of a sinusoidal grey-level ripple at the tuned wavelength.
    """
    ksize = _odd(config.ksize * scale)
    sigma, wavelength = config.sigma * scale, config.wavelength * scale
    half = ksize // 2
    y, x = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
    kernels = np.empty((config.orientations, ksize, ksize), np.complex64)
    for i, theta in enumerate(config.thetas()):
        xr = x * np.cos(theta) + y * np.sin(theta)
        yr = -x * np.sin(theta) + y * np.cos(theta)
        envelope = np.exp(-(xr**2 + (config.gamma * yr) ** 2) / (2 * sigma**2))
        even = cv2.getGaborKernel((ksize, ksize), sigma, theta, wavelength, config.gamma, 0, ktype=cv2.CV_64F)
        odd = cv2.getGaborKernel(
            (ksize, ksize), sigma, theta, wavelength, config.gamma, np.pi / 2, ktype=cv2.CV_64F
        )
        even = even - envelope * (even.sum() / envelope.sum())
        kernels[i] = (even + 1j * odd) * (2.0 / envelope.sum())
    return kernels


@lru_cache(maxsize=16)
def _kernel_spectra(config: GaborConfig, scale: float, padded_shape: tuple[int, int]) -> np.ndarray:
    """DFTs of the kernels placed with their centre at the origin (n, H, W) complex64."""
    kernels = complex_kernels(config, scale)
    half = kernels.shape[1] // 2
    placed = np.zeros((len(kernels), *padded_shape), np.complex64)
    placed[:, : kernels.shape[1], : kernels.shape[2]] = kernels
    placed = np.roll(placed, (-half, -half), axis=(1, 2))
    spectra = np.fft.fft2(placed).astype(np.complex64)
    spectra.setflags(write=False)
    return spectra


def orientation_amplitudes(grey: np.ndarray, config: GaborConfig, scale: float, fill: float) -> np.ndarray:
    """|complex Gabor response| per orientation: (n, H, W) float32 for a float32 (H, W) image.

    The image is padded with `fill` (the cloth's mean grey, which also fills the background) by
    at least a kernel half-width, so the circular DFT convolution equals linear filtering.
    """
    height, width = grey.shape
    ksize = _odd(config.ksize * scale)
    padded_shape = (cv2.getOptimalDFTSize(height + ksize), cv2.getOptimalDFTSize(width + ksize))
    padded = cv2.copyMakeBorder(
        grey, 0, padded_shape[0] - height, 0, padded_shape[1] - width, cv2.BORDER_CONSTANT, value=fill
    )
    image_spectrum = cv2.dft(padded, flags=cv2.DFT_COMPLEX_OUTPUT).view(np.complex64)[..., 0]
    spectra = _kernel_spectra(config, scale, padded_shape)
    amplitudes = np.empty((config.orientations, height, width), np.float32)
    for i in range(config.orientations):
        product = (image_spectrum * spectra[i]).view(np.float32).reshape(*padded_shape, 2)
        response = cv2.idft(product, flags=cv2.DFT_COMPLEX_OUTPUT | cv2.DFT_SCALE)
        amplitudes[i] = cv2.magnitude(response[:height, :width, 0], response[:height, :width, 1])
    return amplitudes


def separate_block_amplitudes(
    grey: np.ndarray, config: GaborConfig, scale: float, row_edges: np.ndarray, col_edges: np.ndarray
) -> np.ndarray:
    """(rows, cols, n) mean |response| of each block filtered on its own, as Algorithm 2 is written.

    Each block sees only its own pixels: it is padded by reflection (cv2.filter2D's default
    border) and the padded blocks are laid out as tiles of one mosaic, so one cv2.filter2D per
    kernel part filters every block at once and a kernel never reaches across a block border.
    The block sum is taken as a mean (sum / block area), as blocks may differ by a pixel in size.
    """
    kernels = complex_kernels(config, scale)
    half = kernels.shape[1] // 2
    height, width = grey.shape
    heights = np.diff(np.append(row_edges, height))
    widths = np.diff(np.append(col_edges, width))
    slot_h, slot_w = int(heights.max()) + 2 * half, int(widths.max()) + 2 * half
    mosaic = np.zeros((len(row_edges) * slot_h, len(col_edges) * slot_w), np.float32)
    for r, (y0, h) in enumerate(zip(row_edges, heights, strict=True)):
        for c, (x0, w) in enumerate(zip(col_edges, widths, strict=True)):
            block = np.ascontiguousarray(grey[y0 : y0 + h, x0 : x0 + w], np.float32)
            tile = cv2.copyMakeBorder(block, half, half, half, half, cv2.BORDER_REFLECT_101)
            mosaic[r * slot_h : r * slot_h + h + 2 * half, c * slot_w : c * slot_w + w + 2 * half] = tile
    strengths = np.empty((len(row_edges), len(col_edges), len(kernels)), np.float64)
    for i, kernel in enumerate(kernels):
        even = cv2.filter2D(mosaic, -1, np.ascontiguousarray(kernel.real))
        odd = cv2.filter2D(mosaic, -1, np.ascontiguousarray(kernel.imag))
        amplitude = cv2.magnitude(even, odd)
        for r, h in enumerate(heights):
            for c, w in enumerate(widths):
                y, x = r * slot_h + half, c * slot_w + half
                strengths[r, c, i] = float(amplitude[y : y + h, x : x + w].mean())
    return strengths
