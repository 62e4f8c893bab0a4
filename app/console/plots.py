"""The live plots' content: rC per step and wrinkle height per step, for the running trial and
the arms of the pair shown, each actor in the colour the image draws its actions in (mWORD red,
the human orange), so a curve and an arrow of one actor look alike.

Pure: curves in, uPlot data, series and scales out (the panel sends them; tests read them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import viser.uplot

from perception.overlay import actor_colour

TARGET_COLOUR = "#495057"  # the stop target: dark grey, dotted, thin: never an actor's colour
PAIR_DASH = (6.0, 4.0)


def actor_hex(actor: str) -> str:
    b, g, r = actor_colour(actor)
    return f"#{r:02x}{g:02x}{b:02x}"


@dataclass(frozen=True)
class Curve:
    """One actor's values per step (None: not measured at that step)."""

    label: str
    actor: str
    values: tuple[float | None, ...]
    dashed: bool = False


def steps_axis(curves: Sequence[Curve], min_steps: int) -> np.ndarray:
    """x = step numbers 0..n: at least the step budget, growing past it."""
    return np.arange(max([len(c.values) for c in curves] + [min_steps + 1]), dtype=float)


def padded(values: Sequence[float | None], length: int) -> np.ndarray:
    out = np.full(length, np.nan)
    out[: len(values)] = [np.nan if v is None else v for v in values]
    return out


def y_range(curves: Sequence[Curve], extra: Sequence[float] = (), floor: float = 0.0) -> tuple[float, float]:
    """The data's range (and `extra` lines') with a tenth of margin: values 0.82–1.0 fill the plot
    instead of sitting in its top fifth of a fixed 0–1.05."""
    values = [v for c in curves for v in c.values if v is not None and np.isfinite(v)] + list(extra)
    if not values:
        return floor, floor + 1.0
    low, high = min(values), max(values)
    margin = max(0.1 * (high - low), 0.01 * max(abs(high), 1e-3), 1e-3)
    return max(floor, low - margin), high + margin


def series(curves: Sequence[Curve], target: str | None) -> tuple[viser.uplot.Series, ...]:
    out = [viser.uplot.Series(label="step")]
    for curve in curves:
        style = viser.uplot.Series(label=curve.label, stroke=actor_hex(curve.actor), width=2)
        if curve.dashed:
            style["dash"] = PAIR_DASH
        out.append(style)
    if target is not None:
        out.append(viser.uplot.Series(label=target, stroke=TARGET_COLOUR, width=1.5, dash=(2.0, 3.0)))
    return tuple(out)


@dataclass(frozen=True)
class PlotContent:
    data: tuple[np.ndarray, ...]
    series: tuple[viser.uplot.Series, ...]
    scales: dict[str, viser.uplot.Scale]


def content(
    curves: Sequence[Curve], min_steps: int, target: float | None = None, floor: float = 0.0
) -> PlotContent:
    """One plot: the curves (and the target line, when given) over a shared step axis."""
    x = steps_axis(curves, min_steps)
    data = [x, *(padded(c.values, len(x)) for c in curves)]
    if target is not None:
        data.append(np.full(len(x), target))
    low, high = y_range(curves, () if target is None else (target,), floor)
    scales = {
        "x": viser.uplot.Scale(time=False, auto=True),
        "y": viser.uplot.Scale(auto=False, range=(low, high)),
    }
    return PlotContent(
        tuple(data), series(curves, None if target is None else f"stop at rC {target:.3f}"), scales
    )


def trial_curves(
    actor: str | None,
    current: Sequence[float | None],
    arms: Sequence[tuple[str, Sequence[float | None]]],
) -> list[Curve]:
    """The trial (solid) and the pair's two arms (dashed), labelled by actor. Always three curves,
    empty where there is none, so the plot's series never change in number (a series list and
    its data arrive as two messages: a page must never see them disagree)."""
    curves = [
        Curve(f"this trial — {actor}", actor, tuple(current)) if actor else Curve("no trial", "human", ())
    ]
    for number in (1, 2):
        if number <= len(arms):
            who, values = arms[number - 1]
            curves.append(Curve(f"pair arm {number} — {who}", who, tuple(values), True))
        else:
            curves.append(Curve(f"pair arm {number}: none shown", "human", (), True))
    return curves
