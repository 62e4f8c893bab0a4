"""Side-by-side trials: two arms (say human, then mWORD) on one task and seed, each starting from
the identical initial state, then compared. Both sessions carry the pair's id and their arm number.

In sim the identical state is the cached task state restored for each arm; on hardware the
operator re-creates the cloth between arms, and the flat reference captured once serves both.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .actions import ActionError
from .engine import Ticket, TrialConfig, TrialEngine
from .records import Stop, TrialLabels


@dataclass
class ArmResult:
    actor: str
    session: str
    coverages: list[float]
    relative: list[float]
    stop: Stop | None
    heights: list[float | None] = field(default_factory=list)  # wrinkle height (mm RMS) per step

    @property
    def steps(self) -> int:
        return len(self.coverages) - 1


@dataclass
class TrialPair:
    engine: TrialEngine
    task: str | None
    seed: int | None
    actors: tuple[str, str]
    arms: list[ArmResult] = field(default_factory=list)
    running: int | None = None
    running_folder: Path | None = None  # the running arm's session: no other trial is taken for it
    pair_id: str = field(default_factory=lambda: secrets.token_hex(4))  # in both sessions' headers

    def _collect(self) -> None:
        trial = self.engine.trial
        if self.running is None or trial is None or trial.folder != self.running_folder:
            return
        self.arms.append(
            ArmResult(
                actor=self.actors[self.running],
                session=str(trial.folder),
                coverages=list(trial.coverages),
                relative=[self.engine.relative(c) or 0.0 for c in trial.coverages],
                stop=trial.stop,
                heights=list(trial.heights),
            )
        )
        self.running = None

    def collect_stopped(self) -> bool:
        """Take the running arm into the table as soon as its trial has stopped (at its stop rule,
        Done, an e-stop), not only when the next arm is asked for; True if it was taken now."""
        trial = self.engine.trial
        if self.running is None or trial is None or trial.stop is None:
            return False
        before = len(self.arms)
        self._collect()
        return len(self.arms) > before

    @property
    def next_actor(self) -> str | None:
        """Who acts in the arm still to run (None once both are done)."""
        return None if self.done else self.actors[len(self.arms)]

    def next_arm(
        self,
        config: TrialConfig | None = None,
        ticket: Ticket | None = None,
        labels: Callable[[str], TrialLabels] = lambda actor: TrialLabels(),
    ) -> str | None:
        """End the running arm (if any) and start the next one with `config` and `labels(actor)`;
        None when both are done."""
        self._collect()
        index = len(self.arms)
        if index >= len(self.actors):
            return None
        self.engine.start_trial(
            self.actors[index],
            self.task,
            self.seed,
            pair_id=self.pair_id,
            pair_arm=index + 1,
            config=config,
            labels=labels(self.actors[index]),
            ticket=ticket,
        )
        self.running = index
        self.running_folder = self.engine.trial.folder if self.engine.trial is not None else None
        return self.actors[index]

    @property
    def done(self) -> bool:
        return len(self.arms) == len(self.actors)

    def table_markdown(self) -> str:
        if not self.arms:
            raise ActionError("no arm has finished yet")
        rows = ["| arm | actor | steps | initial | final | rC |", "|---|---|---|---|---|---|"]
        for number, arm in enumerate(self.arms, start=1):
            rows.append(
                f"| {number} | {arm.actor} | {arm.steps} | {arm.coverages[0]:.4f} | "
                f"{arm.coverages[-1]:.4f} | "
                f"{arm.relative[-1]:.3f} |"
            )
        return "\n".join(rows)
