"""mWORD perception: pure image processing, no I/O and no hardware (docs/ARCHITECTURE.md, "Layers")."""

from .errors import NoClothError, PerceptionError
from .gabor import GaborConfig
from .image import as_bgr
from .mword import MwordConfig, MwordResult, StretchConfig, analyze
from .overlay import OverlayLayers, draw_overlay
from .segmentation import AutoSegmentation, HsvBounds, coverage, segment_cloth

__all__ = [
    "AutoSegmentation",
    "GaborConfig",
    "HsvBounds",
    "MwordConfig",
    "MwordResult",
    "NoClothError",
    "OverlayLayers",
    "PerceptionError",
    "StretchConfig",
    "analyze",
    "as_bgr",
    "coverage",
    "draw_overlay",
    "segment_cloth",
]
