"""A counterbalanced study plan: every participant meets every task and seed (and replicate) under
every arm, and across participants each arm comes first equally often.

The order is a Latin square over participants with ABBA inside each participant: participant k's
first unit (task, seed, replicate) runs the arms rotated by k, and every other unit runs them in
the reverse of that order, so practice and fatigue fall on every arm alike. A plan is a JSON file
(`{"trials": [{"index", "participant", "task", "seed", "arm", "replicate"}, ...]}`, index from 1)
that `mword serve --study` walks (docs/ARCHITECTURE.md, "Studies").
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import msgspec

from perception.errors import ConfigError
from robot.tasks import TASKS

from .policies import HUMAN

ASSISTED = f"{HUMAN}-assisted"  # the human sees mWORD's analysis: does mWORD help people?
HUMAN_ARMS = (HUMAN, ASSISTED)
LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,31}")


class PlannedTrial(msgspec.Struct, frozen=True):
    index: Annotated[int, msgspec.Meta(ge=1)]
    participant: str
    task: str
    seed: Annotated[int, msgspec.Meta(ge=0)]
    arm: str
    replicate: Annotated[int, msgspec.Meta(ge=1)]

    @property
    def policy(self) -> str:
        """Who acts: the human in both human arms, else the arm's policy."""
        return HUMAN if self.arm in HUMAN_ARMS else self.arm


class StudyPlan(msgspec.Struct, frozen=True):
    trials: list[PlannedTrial]

    def __post_init__(self) -> None:
        for position, trial in enumerate(self.trials, start=1):
            if trial.index != position:
                raise ValueError(f"trial {position} has index {trial.index}; indices count 1, 2, 3, …")

    @property
    def participants(self) -> list[str]:
        return list(dict.fromkeys(t.participant for t in self.trials))


def arm_names() -> tuple[str, ...]:
    from .policies import available_policies

    return (*HUMAN_ARMS, *(p for p in available_policies() if p != HUMAN))


def _labels(kind: str, text: str, allowed: Sequence[str] | None = None) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    if not names:
        raise ConfigError(f"--{kind}: give at least one, comma-separated")
    for name in names:
        if allowed is not None and name not in allowed:
            raise ConfigError(f"--{kind}: unknown {name}; choose from {', '.join(allowed)}")
        if allowed is None and not LABEL.fullmatch(name):
            raise ConfigError(
                f"--{kind}: {name!r} is not a label: letters, digits, '_', '.', '-', at most 32, "
                "beginning with a letter or digit"
            )
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"--{kind}: {', '.join(repeated)} given more than once")
    return names


@dataclass(frozen=True)
class StudyDesign:
    participants: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    arms: tuple[str, ...]
    repeats: int = 1

    @classmethod
    def parse(cls, participants: str, tasks: str, seeds: str, arms: str, repeats: int) -> StudyDesign:
        from .evaluation.bench import parse_seeds

        return cls(
            _labels("participants", participants),
            _labels("tasks", tasks, TASKS),
            parse_seeds(seeds),
            _labels("arms", arms, arm_names()),
            repeats,
        )

    def __post_init__(self) -> None:
        if self.repeats < 1:
            raise ConfigError(f"--repeats {self.repeats}: each unit needs at least 1 replicate")
        if len(self.participants) % len(self.arms):
            raise ConfigError(
                f"{len(self.participants)} participant(s) cannot put each of {len(self.arms)} arms first "
                f"equally often: give a multiple of {len(self.arms)} participants"
            )

    def plan(self) -> StudyPlan:
        units = [(t, s, r) for t in self.tasks for s in self.seeds for r in range(1, self.repeats + 1)]
        rows: list[tuple[str, str, int, str, int]] = []
        for k, participant in enumerate(self.participants):
            order = self.arms[k % len(self.arms) :] + self.arms[: k % len(self.arms)]
            for position, (task, seed, replicate) in enumerate(units):
                for arm in order if position % 2 == 0 else order[::-1]:
                    rows.append((participant, task, seed, arm, replicate))
        return StudyPlan([PlannedTrial(i, *row) for i, row in enumerate(rows, start=1)])


def write_plan(plan: StudyPlan, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_bytes(msgspec.json.format(msgspec.json.encode(plan), indent=2) + b"\n")
    temporary.replace(path)


def load_plan(path: Path) -> StudyPlan:
    """A plan file, strictly: a bad value is one ConfigError naming the file and the field."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise ConfigError(f"{path}: cannot be read ({error.strerror or error})") from None
    try:
        plan = msgspec.json.decode(data, type=StudyPlan, strict=True)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise ConfigError(f"{path}: not a study plan ({error})") from None
    arms = arm_names()
    for trial in plan.trials:
        if trial.task not in TASKS or trial.arm not in arms or not LABEL.fullmatch(trial.participant):
            raise ConfigError(
                f"{path}: trial {trial.index}: task {trial.task!r}, arm {trial.arm!r} or participant "
                f"{trial.participant!r} is not one this version runs (tasks {', '.join(TASKS)}; arms "
                f"{', '.join(arms)})"
            )
    if not plan.trials:
        raise ConfigError(f"{path}: the plan has no trials")
    return plan
