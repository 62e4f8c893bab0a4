"""Walking a study plan in the console (`mword serve --study study.json`): the controller picks the
participant, the console starts that participant's next trial of the plan exactly as planned, and
each trial that finishes is marked in `<plan>.progress.jsonl` beside the plan, so a restarted
server resumes where it stopped (docs/ARCHITECTURE.md, "Studies").

A trial counts as done when it finished the way its actor's trials end (the stop rule, Done, or
a policy with nothing to execute: `app.evaluation.results.FINISHED`); one cut short by an e-stop,
a fault or the console closing is run again.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

from perception.errors import ConfigError

from ..engine import TrialSnapshot
from ..evaluation.results import FINISHED
from ..study import PlannedTrial, StudyPlan


def progress_path(plan_path: Path) -> Path:
    return plan_path.with_name(f"{plan_path.stem}.progress.jsonl")


class StudyWalk:
    def __init__(self, plan: StudyPlan, plan_path: Path) -> None:
        self.plan, self.path = plan, progress_path(plan_path)
        self._lock = threading.Lock()
        self.done: dict[int, str] = self._read()  # index → session folder
        self.current: tuple[PlannedTrial, Path] | None = None  # started, not finished yet

    def _read(self) -> dict[int, str]:
        """The finished trials on record; a last line cut off by a crash was never finished."""
        if not self.path.is_file():
            return {}
        done: dict[int, str] = {}
        text = self.path.read_text(encoding="utf-8")
        lines = text.split("\n")
        if lines[-1]:  # cut back to the last complete line, so the next mark starts a line of its own
            with open(self.path, "r+", encoding="utf-8") as handle:
                handle.truncate(len(text.encode("utf-8")) - len(lines[-1].encode("utf-8")))
        for number, line in enumerate(lines[:-1], start=1):
            try:
                entry = json.loads(line)
                index, session = int(entry["index"]), str(entry["session"])
            except (ValueError, KeyError, TypeError):
                raise ConfigError(
                    f"{self.path}:{number}: not a progress line; fix or remove it to resume this study"
                ) from None
            if not 1 <= index <= len(self.plan.trials):
                raise ConfigError(f"{self.path}:{number}: trial {index} is not in this plan")
            done[index] = session
        return done

    def next_for(self, participant: str) -> PlannedTrial | None:
        """The participant's first trial of the plan not done yet (None: they have done them all)."""
        if participant not in self.plan.participants:
            raise ConfigError(f"participant {participant!r} is not in this study's plan")
        return next(
            (t for t in self.plan.trials if t.participant == participant and t.index not in self.done), None
        )

    def started(self, trial: PlannedTrial, folder: Path) -> None:
        with self._lock:
            self.current = (trial, folder)

    def update(self, trial: TrialSnapshot | None) -> PlannedTrial | None:
        """Mark the current study trial done once its session has finished; returns it then."""
        with self._lock:
            current = self.current
            if current is None or trial is None or trial.folder != current[1] or trial.stop is None:
                return None
            self.current = None
            if trial.stop.code not in FINISHED:
                return None
            planned = current[0]
            line = json.dumps(
                {"index": planned.index, "session": str(trial.folder), "stop": str(trial.stop.code)}
            )
            with open(self.path, "a", encoding="utf-8") as handle:
                handle.write(line + "\n")
                handle.flush()
                os.fsync(handle.fileno())
            self.done[planned.index] = str(trial.folder)
            return planned

    def line(self, trial: PlannedTrial) -> str:
        """How every page names the study trial."""
        return (
            f"trial {trial.index} of {len(self.plan.trials)} · participant {trial.participant} · "
            f"{trial.task} seed {trial.seed} · arm {trial.arm}"
        )

    def status(self) -> str:
        current = self.current
        if current is not None:
            return self.line(current[0])
        return f"study: {len(self.done)} of {len(self.plan.trials)} trials done"
