"""The `mword` command line. Each subcommand's handler turns known errors into one clear line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

from perception import HsvBounds, MwordConfig, PerceptionError, analyze, draw_overlay
from perception.gabor import GaborConfig
from perception.segmentation import parse_hsv

from .imageio import ImageFileError, read_image, write_image

USER_ERRORS: tuple[type[Exception], ...] = (PerceptionError, ImageFileError, OSError)


def _mword_config(args: argparse.Namespace) -> MwordConfig:
    if (args.hsv_lo is None) != (args.hsv_hi is None):
        raise PerceptionError("give both --hsv-lo and --hsv-hi, or neither for automatic segmentation")
    hsv = None if args.hsv_lo is None else HsvBounds(parse_hsv(args.hsv_lo), parse_hsv(args.hsv_hi))
    return MwordConfig(hsv=hsv, grid=(args.grid, args.grid), gabor=GaborConfig(orientations=args.orientations))


def cmd_analyze(args: argparse.Namespace) -> int:
    config = _mword_config(args)
    image = read_image(args.image)
    result = analyze(image, config)
    if args.overlay:
        from perception import as_bgr

        write_image(args.overlay, draw_overlay(as_bgr(image), result))
    print(json.dumps(result.to_dict(include_mask=False)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mword", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = commands.add_parser("analyze", help="run mWORD on one image and print the result as JSON")
    p.add_argument("image", help="top-down cloth image (PNG, JPEG, ...)")
    p.add_argument("--overlay", metavar="OUT.png", help="also write the image with arrows, heatmap and action")
    p.add_argument("--hsv-lo", metavar="H,S,V", help="lower HSV bound (OpenCV ranges: H 0-179)")
    p.add_argument("--hsv-hi", metavar="H,S,V", help="upper HSV bound")
    p.add_argument("--grid", type=int, default=12, metavar="N", help="N×N blocks (default 12)")
    p.add_argument("--orientations", type=int, default=8, metavar="N", help="Gabor orientations (default 8)")
    p.set_defaults(handler=cmd_analyze)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except USER_ERRORS as error:
        print(f"mword {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
