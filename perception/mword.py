"""mWORD (the seed's Algorithms 1 and 2 plus the operation-point rule) as one pure function.

`analyze(image)` → `MwordResult`: cloth mask and coverage, centre of mass, per-block wrinkle
magnitude and outward stretch direction, the most wrinkled (centre) block, the operation point and
a stretch distance. Two findings shape it (see docs/ARCHITECTURE.md): the cloth outline is a strong edge that
would beat every wrinkle, so the background is filled with the cloth's mean grey and responses
count only inside an eroded mask; and the magnitude is the orientation contrast (max − min over θ
of the block's summed response) so isotropic texture and flat cloth score ~0. The thesis's own
version stays one setting away (`MwordConfig.mode`), and `ranked_proposals` gives the next blocks to
try when the robot cannot execute the first proposal.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import cv2
import numpy as np

from .errors import NoClothError, PerceptionError
from .gabor import GaborConfig, orientation_amplitudes, separate_block_amplitudes
from .image import as_bgr
from .operation_point import choose_operation_block
from .segmentation import AutoSegmentation, HsvBounds, coverage, segment_cloth
from .strict import convert

MIN_BLOCK_PX = 8
OperationRule = Literal["neighbour", "centre-fallback", "none"]
AnalysisMode = Literal["project", "thesis-literal"]
MAX_GRID = 64  # blocks per side; more would leave blocks of a few pixels on any camera here


DEFAULT_STRETCH_M = 0.09  # on the cloth: the thesis's 90 px on our 720² sim frame is 8.7 cm


@dataclass(frozen=True)
class StretchConfig:
    """How far to stretch.

    "fixed" is the thesis's experimental choice (one distance for mWORD and the human). `fixed_m`
    states it on the cloth, in metres, so every rig pushes the same physical distance: the trial
    converts it to `fixed_px` through the rig's own camera geometry before anything is analysed
    (`app.engine.TrialConfig.for_frame`). `fixed_m` None keeps `fixed_px` as given — the thesis's
    literal pixels, and what perception alone (no geometry) always uses. "magnitude" grows
    linearly from `min_px` to `max_px` as the centre block's magnitude goes from 0 to
    `full_scale_magnitude`.
    """

    mode: Literal["fixed", "magnitude"] = "fixed"
    fixed_m: float | None = DEFAULT_STRETCH_M
    fixed_px: float = 90.0
    min_px: float = 40.0
    max_px: float = 160.0
    full_scale_magnitude: float = 20.0

    def __post_init__(self) -> None:
        if self.mode not in ("fixed", "magnitude"):
            raise PerceptionError(f"stretch mode must be 'fixed' or 'magnitude', got {self.mode!r}")
        if self.fixed_m is not None and not 0.005 <= self.fixed_m <= 0.5:
            raise PerceptionError(
                f"stretch fixed_m must be 0.005 to 0.5 m (or null for pixels), got {self.fixed_m}"
            )
        if self.fixed_px <= 0 or not (0 < self.min_px <= self.max_px) or self.full_scale_magnitude <= 0:
            raise PerceptionError(
                "stretch distances must be positive with min_px <= max_px, got "
                f"fixed_px={self.fixed_px} min_px={self.min_px} max_px={self.max_px}"
            )

    def distance(self, magnitude: float) -> float:
        if self.mode == "fixed":
            return self.fixed_px
        fraction = min(1.0, max(0.0, magnitude / self.full_scale_magnitude))
        return self.min_px + (self.max_px - self.min_px) * fraction


@dataclass(frozen=True)
class MwordConfig:
    """Everything `analyze` can be tuned with; the defaults suit a 720² top-down frame.

    `edge_margin_px` is how far inside the cloth outline responses start to count (None: half
    the kernel size, so no kernel that counts overlaps the outline). `operation_tie_fraction`
    of the centre block's magnitude is how close two operation candidates must be to count as
    a tie (broken by outward alignment).

    `mode` "thesis-literal" is the seed's Algorithm 2 as written, so the project's changes can be
    measured against it: the background left black by the segmentation (no fill, no eroded mask),
    each block filtered on its own, and magnitude m = max_i L(i) instead of the orientation
    contrast. Everything else (kernels, analysis resolution, operation-point rule, stretch) is shared.
    """

    hsv: HsvBounds | None = None
    auto_segmentation: AutoSegmentation = AutoSegmentation()
    grid: tuple[int, int] = (12, 12)
    gabor: GaborConfig = GaborConfig()
    stretch: StretchConfig = StretchConfig()
    edge_margin_px: float | None = None
    min_cloth_fraction: float = 0.5
    operation_tie_fraction: float = 0.02
    mode: AnalysisMode = "project"

    def __post_init__(self) -> None:
        if self.mode not in ("project", "thesis-literal"):
            raise PerceptionError(f"mWORD mode must be 'project' or 'thesis-literal', got {self.mode!r}")
        rows, cols = self.grid
        if not (3 <= rows <= MAX_GRID and 3 <= cols <= MAX_GRID):
            raise PerceptionError(
                f"the block grid must be 3×3 to {MAX_GRID}×{MAX_GRID} blocks (3×3 to have "
                f"neighbours), got {rows}×{cols}"
            )

    @property
    def margin_px(self) -> float:
        return self.gabor.ksize / 2 if self.edge_margin_px is None else self.edge_margin_px

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "mWORD config") -> MwordConfig:
        """Inverse of `to_dict`, for config files: strict types, unknown keys are an error."""
        return convert(data, cls, source)


@dataclass
class MwordResult:
    """Everything mWORD decided about one frame. Pixel frame: (u, v) = (x right, y down)."""

    mask: np.ndarray
    coverage: float
    com: tuple[float, float]
    magnitude: np.ndarray
    direction: np.ndarray
    center_block: tuple[int, int]
    stretch_direction: tuple[float, float]
    operation_block: tuple[int, int]
    operation_point: tuple[float, float] | None
    operation_rule: OperationRule
    stretch_distance_px: float
    image_size: tuple[int, int]
    grid: tuple[int, int]
    cloth_fraction: np.ndarray = field(repr=False)

    @property
    def block_size(self) -> tuple[float, float]:
        """(height, width) of one block in pixels."""
        return self.image_size[0] / self.grid[0], self.image_size[1] / self.grid[1]

    def block_center(self, row: int, col: int) -> tuple[float, float]:
        block_h, block_w = self.block_size
        return (col + 0.5) * block_w, (row + 0.5) * block_h

    @property
    def stretch_end(self) -> tuple[float, float] | None:
        """Where the push ends in pixels: operation point + distance · direction."""
        if self.operation_point is None:
            return None
        u, v = self.operation_point
        dx, dy = self.stretch_direction
        return u + dx * self.stretch_distance_px, v + dy * self.stretch_distance_px

    def to_dict(self, include_mask: bool = True) -> dict[str, Any]:
        data: dict[str, Any] = {
            "coverage": self.coverage,
            "com": list(self.com),
            "image_size": list(self.image_size),
            "grid": list(self.grid),
            "magnitude": self.magnitude.astype(float).round(4).tolist(),
            "direction": self.direction.astype(float).round(4).tolist(),
            "center_block": list(self.center_block),
            "stretch_direction": list(self.stretch_direction),
            "operation_block": list(self.operation_block),
            "operation_point": None if self.operation_point is None else list(self.operation_point),
            "operation_rule": self.operation_rule,
            "stretch_distance_px": self.stretch_distance_px,
            "stretch_end": None if self.stretch_end is None else list(self.stretch_end),
        }
        if include_mask:
            data["mask"] = self.mask.astype(int).tolist()
        return data


def _block_edges(length: int, count: int) -> np.ndarray:
    return np.round(np.arange(count) * (length / count)).astype(np.intp)


def _block_means(stack: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """Mean of each block for (..., H, W) → (..., rows, cols); blocks may differ by a pixel."""
    height, width = stack.shape[-2:]
    row_edges, col_edges = _block_edges(height, grid[0]), _block_edges(width, grid[1])
    sums = np.add.reduceat(np.add.reduceat(stack, row_edges, axis=-2), col_edges, axis=-1)
    heights = np.diff(np.append(row_edges, height))
    widths = np.diff(np.append(col_edges, width))
    return sums / np.outer(heights, widths)


def _check_size(shape: tuple[int, int], config: MwordConfig) -> None:
    rows, cols = config.grid
    need_h, need_w = rows * MIN_BLOCK_PX, cols * MIN_BLOCK_PX
    if shape[0] < need_h or shape[1] < need_w:
        raise PerceptionError(
            f"image {shape[1]}×{shape[0]} is too small for a {rows}×{cols} grid: blocks need at least "
            f"{MIN_BLOCK_PX} px, so at least {need_w}×{need_h}; use a smaller grid (--grid)"
        )


def block_directions(
    strengths: np.ndarray,
    thetas: np.ndarray,
    centers_u: np.ndarray,
    centers_v: np.ndarray,
    com: tuple[float, float],
    contrast: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-block magnitude and outward unit direction from (rows, cols, n) summed responses.

    The magnitude is the orientation contrast max − min over θ (`contrast`), or Algorithm 2's
    m = max_i L(i). The argmax θ is the normal to the wrinkles, so d = (cos θ, sin θ); it is
    flipped when a·d < 0 with a = block centre − CoM (Algorithm 2). Blocks with zero magnitude
    get d = 0.
    """
    magnitude = strengths.max(axis=-1) - (strengths.min(axis=-1) if contrast else 0.0)
    theta = thetas[np.argmax(strengths, axis=-1)]
    direction = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    outward = np.stack([centers_u - com[0], centers_v - com[1]], axis=-1)
    flip = np.where(np.sum(outward * direction, axis=-1) < 0, -1.0, 1.0)
    direction *= flip[..., None]
    direction[magnitude <= 0] = 0.0
    return magnitude, direction


@dataclass(frozen=True)
class Proposal:
    """One block taken as the centre block: its operation block and point, and its stretch."""

    center_block: tuple[int, int]
    operation_block: tuple[int, int]
    operation_rule: OperationRule
    operation_point: tuple[float, float]
    stretch_direction: tuple[float, float]


def _propose(
    magnitude: np.ndarray,
    direction: np.ndarray,
    cloth_fraction: np.ndarray,
    com: tuple[float, float],
    block_size: tuple[float, float],
    center_block: tuple[int, int],
    config: MwordConfig,
) -> Proposal:
    block_h, block_w = block_size
    center_u, center_v = (center_block[1] + 0.5) * block_w, (center_block[0] + 0.5) * block_h
    chosen = choose_operation_block(
        magnitude,
        center_block,
        (center_u - com[0], center_v - com[1]),
        block_size,
        cloth_fraction,
        config.min_cloth_fraction,
        config.operation_tie_fraction * float(magnitude[center_block]),
    )
    row, col = chosen if chosen is not None else center_block
    dx, dy = direction[center_block]
    return Proposal(
        center_block,
        (row, col),
        "neighbour" if chosen is not None else "centre-fallback",
        ((col + 0.5) * block_w, (row + 0.5) * block_h),
        (float(dx), float(dy)),
    )


def propose_from(result: MwordResult, center_block: tuple[int, int], config: MwordConfig) -> Proposal:
    """The operation-point rule (`choose_operation_block`) around `center_block`, with that
    block's outward direction: what mWORD proposes when `center_block` is the one to start with."""
    return _propose(
        result.magnitude,
        result.direction,
        result.cloth_fraction,
        result.com,
        result.block_size,
        center_block,
        config,
    )


def ranked_proposals(result: MwordResult, config: MwordConfig) -> Iterator[Proposal]:
    """mWORD's proposal for every block with a wrinkle, most wrinkled first (ties in row-major
    order, as `analyze` breaks them): the first is `analyze`'s own; the rest are the fallbacks
    when the robot cannot execute it."""
    flat = result.magnitude.ravel()
    for index in np.argsort(-flat, kind="stable"):
        if flat[index] <= 0:
            return
        row, col = divmod(int(index), result.grid[1])
        yield propose_from(result, (row, col), config)


def _literal_strengths(
    grey: np.ndarray,
    mask: np.ndarray,
    kept: tuple[slice, slice],
    config: MwordConfig,
    small_size: tuple[int, int],
) -> np.ndarray:
    """Algorithm 1 + 2 as written: the background blacked out by the segmentation (no fill, no
    eroded mask) and each block filtered on its own, at the same analysis resolution as mWORD."""
    cloth_only = grey[kept] * mask[kept].view(np.uint8)
    small = cv2.resize(cloth_only, small_size, interpolation=cv2.INTER_AREA).astype(np.float32)
    row_edges, col_edges = (
        _block_edges(small.shape[0], config.grid[0]),
        _block_edges(small.shape[1], config.grid[1]),
    )
    return separate_block_amplitudes(small, config.gabor, config.gabor.scale, row_edges, col_edges)


def _project_strengths(
    small_grey: np.ndarray,
    small_fraction: np.ndarray,
    grey: np.ndarray,
    mask: np.ndarray,
    config: MwordConfig,
) -> np.ndarray:
    """The project's mWORD: background filled with the cloth's mean grey, the whole frame filtered
    once per orientation, responses counted only inside the mask eroded by `margin_px`."""
    gabor = config.gabor
    small_mask = small_fraction >= 0.5
    fill = float(small_grey[small_mask].mean()) if small_mask.any() else float(grey[mask].mean())
    small_grey[~small_mask] = fill
    margin = int(round(config.margin_px * gabor.scale))
    valid = np.asarray(small_mask, np.uint8)
    if margin > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1))
        valid = np.asarray(cv2.erode(valid, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=1), np.uint8)
    amplitudes = orientation_amplitudes(small_grey, gabor, gabor.scale, fill)
    amplitudes *= valid[None].astype(np.float32)
    return np.moveaxis(_block_means(amplitudes, config.grid), 0, -1)


def analyze(image_bgr: np.ndarray, config: MwordConfig | None = None) -> MwordResult:
    """Run mWORD on one top-down frame. Raises PerceptionError (NoClothError) on bad input."""
    config = config or MwordConfig()
    image = as_bgr(image_bgr)
    height, width = image.shape[:2]
    _check_size((height, width), config)
    mask = segment_cloth(image, config.hsv, config.auto_segmentation)
    if not mask.any():
        raise NoClothError(
            "no cloth found in the image: automatic segmentation needs a saturated cloth on a "
            "low-saturation table; otherwise pass HSV bounds (--hsv-lo/--hsv-hi)"
        )
    # The mask's bytes are 0/1, so plain moments equal binary ones (binaryImage=True is 6× slower).
    moments = cv2.moments(mask.view(np.uint8))
    com = (moments["m10"] / moments["m00"], moments["m01"] / moments["m00"])

    gabor = config.gabor
    small_size = (max(1, width // gabor.decimation), max(1, height // gabor.decimation))
    # Shrink the largest whole multiple of the decimation (a frame that is not one, 1280 by 6 say,
    # loses its last few columns here): a whole factor keeps INTER_AREA on its fast path (4× faster).
    kept = (slice(0, small_size[1] * gabor.decimation), slice(0, small_size[0] * gabor.decimation))
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    small_fraction = cv2.resize(
        mask[kept].view(np.uint8).astype(np.float32), small_size, interpolation=cv2.INTER_AREA
    )
    literal = config.mode == "thesis-literal"
    if literal:
        strengths = _literal_strengths(grey, mask, kept, config, small_size)
    else:
        small_grey = cv2.resize(grey[kept], small_size, interpolation=cv2.INTER_AREA).astype(np.float32)
        strengths = _project_strengths(small_grey, small_fraction, grey, mask, config)
    cloth_fraction = _block_means(small_fraction, config.grid)

    rows, cols = config.grid
    centers_v, centers_u = np.mgrid[0:rows, 0:cols].astype(np.float64)
    centers_u, centers_v = (centers_u + 0.5) * (width / cols), (centers_v + 0.5) * (height / rows)
    magnitude, direction = block_directions(
        strengths, gabor.thetas(), centers_u, centers_v, com, contrast=not literal
    )
    # The result holds float32; every decision (here and in ranked_proposals) is made on it.
    magnitude, direction = magnitude.astype(np.float32), direction.astype(np.float32)
    cloth_fraction = cloth_fraction.astype(np.float32)
    com = (float(com[0]), float(com[1]))
    center = np.unravel_index(int(np.argmax(magnitude)), magnitude.shape)
    center_block = (int(center[0]), int(center[1]))
    peak = float(magnitude[center_block])
    block_size = (height / rows, width / cols)
    proposal = _propose(magnitude, direction, cloth_fraction, com, block_size, center_block, config)
    stretch = direction[center_block]
    return MwordResult(
        mask=mask,
        coverage=coverage(mask),
        com=com,
        magnitude=magnitude,
        direction=direction,
        center_block=center_block,
        stretch_direction=(float(stretch[0]), float(stretch[1])),
        operation_block=proposal.operation_block if peak > 0 else center_block,
        operation_point=proposal.operation_point if peak > 0 else None,
        operation_rule=proposal.operation_rule if peak > 0 else "none",
        stretch_distance_px=float(config.stretch.distance(peak)),
        image_size=(height, width),
        grid=config.grid,
        cloth_fraction=cloth_fraction,
    )
