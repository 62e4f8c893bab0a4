"""The session record's schema: one module of typed structs that every writer and reader shares.

The engine builds these; the console, the bench, the report and the replay read them. A session's
`session.json` is a `SessionHeader`, each line of `steps.jsonl` a `StepRecord`
(docs/ARCHITECTURE.md, "The session record"). How a trial ended is a `StopCode` — readers switch on
the code, never on the wording of `Outcome.detail`, which is for people and may change.

Every struct is frozen, and keys a newer writer added are ignored on reading. Format 2 is what
this version writes. Format 1 (before stop codes) is read by `upgrade_v1_header`,
the one place that still interprets the old prose stop reasons. Loading is strict: a field of the
wrong type or out of range is one `msgspec.ValidationError` naming its path (`$.outcome.steps`).
"""

from __future__ import annotations

import enum
from typing import Annotated, Any

import msgspec

FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)

Fraction = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Coverage = Annotated[float, msgspec.Meta(gt=0.0, le=1.0)]  # a flat reference of 0 divides nothing
Count = Annotated[int, msgspec.Meta(ge=0)]
Pixel = tuple[float, float]
Point3 = tuple[float, float, float]


class StopCode(enum.StrEnum):
    """Why a trial ended. Serialises to exactly these strings (docs/ARCHITECTURE.md)."""

    FLAT = "flat"  # the stop rule: rC above the target
    STEP_LIMIT = "step_limit"  # the stop rule: the step budget spent
    REFUSED = "refused"  # the policy had nothing the safety checks would execute
    ESTOP = "estop"  # the e-stop interrupted a push
    FAULT = "fault"  # the robot failed, or a step could not be recorded
    OPERATOR = "operator"  # a person ended it (Done, Stop)
    NEW_TRIAL = "new_trial"  # another trial was started on the same engine
    CLOSED = "closed"  # the console or runner shut down with the trial open


class Stop(msgspec.Struct, frozen=True):
    """A stop code and the sentence an operator reads."""

    code: StopCode
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.code}: {self.detail}" if self.detail else str(self.code)

    @property
    def refused(self) -> bool:
        return self.code is StopCode.REFUSED


class PixelPush(msgspec.Struct, frozen=True):
    """The push as decided, in image pixels (u right, v down) on camera frame `frame_index`."""

    start: Pixel
    end: Pixel
    source: str
    frame_index: int | None = None


class MetrePush(msgspec.Struct, frozen=True):
    """The push the robot was sent, in the base frame (robot.protocols.Push)."""

    point: Point3
    direction: tuple[float, float]
    distance: Annotated[float, msgspec.Meta(gt=0.0)]
    requested_distance: Annotated[float, msgspec.Meta(gt=0.0)]


class PushRecord(msgspec.Struct, frozen=True):
    """One push, as decided (pixels) and as sent (metres; None when it was refused before mapping).

    `tries` counts the proposals a policy drew before one passed the safety checks.
    """

    pixels: PixelPush
    metres: MetrePush | None = None
    tries: Annotated[int, msgspec.Meta(ge=1)] = 1

    @property
    def shortened(self) -> bool:
        """The safety checks shortened the push below what the pixels asked for."""
        return self.metres is not None and self.metres.distance < self.metres.requested_distance - 1e-9


class RobotReport(msgspec.Struct, frozen=True):
    """What the robot did (robot.protocols.PushReport): where the drag really ended, and how long."""

    message: str
    duration_s: float
    sim_time_s: float | None
    start: Point3
    end: Point3


class MwordSummary(msgspec.Struct, frozen=True):
    """mWORD's decision on the step's frame — what the replay draws without re-analysing a JPEG."""

    center_block: tuple[int, int]
    stretch_direction: tuple[float, float]
    operation_point: Pixel | None
    stretch_end: Pixel | None
    operation_rule: str
    max_magnitude: float
    com: Pixel


class StepRecord(msgspec.Struct, frozen=True):
    """One line of steps.jsonl. Step 0 is the initial observation (`policy` "observation", no action).

    `policy` is who acted (a trial may switch actor); `estopped` marks a push the e-stop interrupted;
    `fault` the robot's message when motion failed; `problem` why the frame had no analysis;
    `think_s` the seconds from the step's frame being shown to Execute (None: no person pressed it);
    `height_rms_mm` and `max_ridge_mm` the wrinkle height over the cloth's mask from the depth
    image (perception.height; None where the camera gives no depth). Coverage is blind to wrinkles
    inside the outline; the height sees them.
    """

    step: Count
    coverage: Fraction
    relative_coverage: Annotated[float, msgspec.Meta(ge=0.0)] | None
    policy: str = "observation"
    started: str = ""
    ended: str = ""
    normalized_improvement: float | None = None
    action: PushRecord | None = None
    robot: RobotReport | None = None
    fault: str | None = None
    problem: str | None = None
    estopped: bool = False
    mword: MwordSummary | None = None
    frame: str | None = None
    frame_error: str | None = None
    think_s: Annotated[float, msgspec.Meta(ge=0.0)] | None = None
    height_rms_mm: Annotated[float, msgspec.Meta(ge=0.0)] | None = None  # wrinkle height (depth cameras)
    max_ridge_mm: Annotated[float, msgspec.Meta(ge=0.0)] | None = None

    @property
    def pixels(self) -> tuple[Pixel, Pixel] | None:
        """The push's (start, end) in pixels, if this step acted."""
        return None if self.action is None else (self.action.pixels.start, self.action.pixels.end)


class StopRuleRecord(msgspec.Struct, frozen=True):
    target_relative_coverage: Annotated[float, msgspec.Meta(gt=0.0, le=1.5)]
    max_steps: Annotated[int, msgspec.Meta(ge=1, le=10_000)]


class TrialConfigRecord(msgspec.Struct, frozen=True):
    """The trial's settings as they were at its start. `mword` is `perception.MwordConfig.to_dict()`
    (checked by `MwordConfig.from_dict` where it is used); `profile` names the file it came from."""

    mword: dict[str, Any] = msgspec.field(default_factory=dict)
    stop: StopRuleRecord | None = None
    min_push_fraction: Fraction | None = None
    profile: str | None = None


class IntrinsicsRecord(msgspec.Struct, frozen=True):
    width: Annotated[int, msgspec.Meta(ge=1)]
    height: Annotated[int, msgspec.Meta(ge=1)]
    fx: Annotated[float, msgspec.Meta(gt=0.0)]
    fy: Annotated[float, msgspec.Meta(gt=0.0)]
    cx: float
    cy: float
    distortion: list[float] = msgspec.field(default_factory=list)


class CameraRecord(msgspec.Struct, frozen=True):
    intrinsics: IntrinsicsRecord


class Outcome(msgspec.Struct, frozen=True):
    """How the trial ended; written into session.json once, when it stops."""

    stop: Stop
    steps: Count
    reference_coverage: Coverage
    initial_coverage: Fraction
    final_coverage: Fraction
    relative_coverage: float
    normalized_improvement: float | None
    actors: list[str]
    ended: str


class TrialLabels(msgspec.Struct, frozen=True):
    """Who ran the trial and under what condition: the labels a study groups sessions by.

    `shown_layers` lists the overlay layers the acting page showed (None: not recorded); on hardware
    `cloth` and `replicate` stand where sim sessions have their seed.
    """

    participant: str | None = None
    condition: str | None = None
    shown_layers: list[str] | None = None
    cloth: str | None = None
    replicate: Count | None = None


class SessionHeader(TrialLabels, frozen=True, kw_only=True):
    """session.json. Written when the trial starts, rewritten atomically with its `outcome`; it
    carries its trial's labels at the top level (`participant`, `shown_layers`, ...)."""

    format_version: int
    id: str
    policy: str
    reference_coverage: Coverage
    created: str = ""
    backend: str = ""
    camera: CameraRecord | None = None
    task: str | None = None
    seed: int | None = None
    config: TrialConfigRecord = msgspec.field(default_factory=TrialConfigRecord)
    pair_id: str | None = None
    pair_arm: int | None = None
    actors: list[str] = msgspec.field(default_factory=list)
    outcome: Outcome | None = None


# --- format 1 -------------------------------------------------------------------------------------
# Format 1 wrote the stop reason as a sentence. These are the sentences its engine wrote, by how they
# begin; "could not act" stood in the middle ("mword could not act: …").
_V1_PREFIXES = (
    ("flat", StopCode.FLAT),
    ("step limit", StopCode.STEP_LIMIT),
    ("e-stop", StopCode.ESTOP),
    ("ended: a new trial was started", StopCode.NEW_TRIAL),
    ("stopped by the operator before the stop rule", StopCode.CLOSED),
)


def v1_stop(reason: str) -> Stop:
    """The stop code a format-1 stop reason meant (the only reader of that prose)."""
    if "could not act" in reason:
        return Stop(StopCode.REFUSED, reason)
    for prefix, code in _V1_PREFIXES:
        if reason.startswith(prefix):
            return Stop(code, reason[len(prefix) :].lstrip(":").strip() or reason)
    return Stop(StopCode.OPERATOR, reason)


def upgrade_v1_header(header: dict[str, Any]) -> dict[str, Any]:
    """A format-1 header in format 2's shape (stop reason → `Stop`), ready for strict conversion."""
    upgraded = dict(header)
    outcome = upgraded.get("outcome")
    if isinstance(outcome, dict) and "stop_reason" in outcome:
        outcome = dict(outcome)
        reason = outcome.pop("stop_reason")
        outcome["stop"] = v1_stop(str(reason))
        for key in ("pair_id", "pair_arm"):
            if upgraded.get(key) is None and outcome.get(key) is not None:
                upgraded[key] = outcome[key]
        upgraded["outcome"] = outcome
    return upgraded
