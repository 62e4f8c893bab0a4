"""`mword bench`: policies × tasks × seeds, run as worker processes or Ray tasks, resumable.

Each trial is `app.evaluation.trials.run_trial` writing `<out>/sessions/<policy>-<task>-seed<seed>/`. A rerun
into the same --out keeps the sessions that finished and reruns torn ones; results.csv and
results.md are rewritten after every finished trial, coverage.png when the run ends (also on Ctrl-C,
which cancels the queued trials). A trial that fails is recorded as failed and the others go on.
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from perception import MwordConfig
from perception.errors import ConfigError
from robot.tasks import TASKS

from ..engine import StopRule
from ..policies import HUMAN
from ..profiles import Profile
from ..records import SessionHeader
from ..session import FRAMES, HEADER, STEPS, SessionError, load_session
from ..thesis import MAX_STEPS
from .collect import collect_sessions
from .lock import OutLock
from .report import BenchReport, FailedTrial, Skipped, write_reports
from .results import TrialResult, is_complete, recorded_stop_rule, session_result
from .runners import Outcome, Runner
from .trials import TrialSpec

SESSION_FILES = {HEADER, STEPS, FRAMES, f".{HEADER}.tmp"}  # .tmp: left by format-1 writers


MAX_SEEDS = (
    1_000_000  # far more than any bench runs (0-999 and 1000-1999 are the sets), far less than memory holds
)


def parse_seeds(text: str) -> tuple[int, ...]:
    """'0-19', '0,3,5' or '2'; ranges ascend, seeds are ≥ 0 and given once, at most MAX_SEEDS in
    all. Linear in the seeds given: the count is checked before a range is expanded."""
    seeds: list[int] = []
    for part in text.split(","):
        try:
            low, high = (int(x) for x in part.split("-")) if "-" in part else (int(part), int(part))
        except ValueError:
            raise ConfigError(
                f"seeds {text!r}: use a range like 0-19 or a list like 0,3,5 (seeds ≥ 0)"
            ) from None
        if high < low:
            raise ConfigError(f"seeds {text!r}: the range {part} is empty (write {high}-{low})")
        if len(seeds) + (high - low + 1) > MAX_SEEDS:
            raise ConfigError(f"seeds {text!r}: more than {MAX_SEEDS:,} seeds; give a smaller range")
        seeds.extend(range(low, high + 1))
    repeated = sorted(seed for seed, count in Counter(seeds).items() if count > 1)
    if repeated:
        raise ConfigError(f"seeds {text!r}: {', '.join(map(str, repeated))} given more than once")
    return tuple(seeds)


def _names(kind: str, text: str, allowed: Sequence[str]) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    if not names:
        raise ConfigError(f"--{kind}: give at least one of {', '.join(allowed)}")
    unknown = [n for n in names if n not in allowed]
    if unknown:
        raise ConfigError(f"--{kind}: unknown {', '.join(unknown)}; choose from {', '.join(allowed)}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"--{kind}: {', '.join(repeated)} given more than once")
    return names


@dataclass(frozen=True)
class BenchPlan:
    policies: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    out: Path
    max_steps: int = MAX_STEPS
    baseline: str = "outward-random"  # the strongest image-only baseline: the headline comparison
    human_root: Path | None = None
    profile: Profile = Profile("default", MwordConfig())  # perception settings for every trial
    repeats: int = 1  # runs of each stochastic policy per task and seed; the others run once

    @classmethod
    def parse(
        cls,
        policies: str,
        tasks: str,
        seeds: str,
        out: Path,
        max_steps: int,
        baseline: str,
        human_root: Path | None,
        profile: Profile = Profile("default", MwordConfig()),
        repeats: int = 1,
    ) -> BenchPlan:
        from ..policies import available_policies

        names = sorted(p for p in available_policies() if p != HUMAN)
        return cls(
            _names("policies", policies, names),
            _names("tasks", tasks, TASKS),
            parse_seeds(seeds),
            out,
            max_steps,
            baseline,
            human_root,
            profile,
            repeats,
        )

    def __post_init__(self) -> None:
        if self.max_steps < 1:
            raise ConfigError(f"--max-steps {self.max_steps}: a trial needs at least 1 step")
        if self.repeats < 1:
            raise ConfigError(f"--repeats {self.repeats}: run each stochastic policy at least once per seed")
        if len(self.policies) > 1 and self.baseline not in self.policies:
            raise ConfigError(f"--baseline {self.baseline} is not among --policies {','.join(self.policies)}")

    @property
    def target(self) -> float:
        return StopRule().target_relative_coverage

    def replicates(self, policy: str) -> tuple[int | None, ...]:
        """The replicate labels a policy runs each seed under: 1…K for a stochastic policy when
        --repeats K > 1, else one unlabelled run (a deterministic policy repeated would only
        repeat itself)."""
        from ..policies import policy_factory

        if self.repeats > 1 and policy_factory(policy).stochastic:
            return tuple(range(1, self.repeats + 1))
        return (None,)

    def specs(self) -> list[TrialSpec]:
        return [
            TrialSpec(
                p,
                t,
                s,
                self.max_steps,
                self.out / "sessions" / f"{p}-{t}-seed{s}{'' if r is None else f'-rep{r}'}",
                mword=self.profile.mword,
                profile=self.profile.name,
                replicate=r,
            )
            for p in self.policies
            for t in self.tasks
            for s in self.seeds
            for r in self.replicates(p)
        ]


def _is_session_folder(folder: Path) -> bool:
    return all(child.name in SESSION_FILES for child in folder.iterdir())


def resume(plan: BenchPlan) -> tuple[list[TrialResult], list[TrialSpec]]:
    """Split the plan into trials already finished in --out and trials to run (torn ones cleared)."""
    done, todo = [], []
    for spec in plan.specs():
        folder = spec.out
        assert folder is not None
        if not folder.exists():
            todo.append(spec)
            continue
        if not folder.is_dir() or not _is_session_folder(folder):
            raise ConfigError(
                f"{folder} is in the way of a bench session and is not one; move it or use another --out"
            )
        try:
            session = load_session(folder)
            header = session.header
            budget = recorded_stop_rule(header)[1]
            recorded = (
                header.policy,
                header.task,
                header.seed,
                spec.max_steps if budget is None else budget,
                header.config.profile or "default",
                header.replicate,
            )
            wanted = (spec.policy, spec.task, spec.seed, spec.max_steps, spec.profile, spec.replicate)
            if recorded != wanted:
                raise ConfigError(
                    f"{folder} holds a trial with policy, task, seed, max steps, profile, replicate "
                    f"{recorded}, not "
                    f"this bench's {wanted}; use another --out"
                )
            if is_complete(session):
                done.append(session_result(session, "bench", spec.max_steps))
                continue
        except SessionError:
            pass
        shutil.rmtree(folder)  # torn (crash, Ctrl-C, failure): run it again from the start
        todo.append(spec)
    return done, todo


def human_results(plan: BenchPlan) -> tuple[list[TrialResult], list[Skipped]]:
    """Console sessions that join the bench: human arms on its tasks and seeds, and the other arm of
    any side-by-side pair they belong to, read by `collect_sessions` (every repeat counts). Unreadable,
    empty and incomplete ones are listed with the reason."""
    root = plan.human_root
    if root is None or not root.is_dir():
        return [], []

    def joins(header: SessionHeader) -> bool:
        on_plan = header.task in plan.tasks and header.seed in plan.seeds
        return on_plan and (header.policy == HUMAN or header.pair_id is not None)

    collected = collect_sessions([root], "console", plan.max_steps, plan.target, joins)
    humans = [r for r in collected.results if r.policy == HUMAN]
    pair_ids = {r.pair_id for r in humans if r.pair_id is not None}
    partners = [r for r in collected.results if r.policy != HUMAN and r.pair_id in pair_ids]
    return humans + partners, list(collected.listed())


@dataclass(frozen=True)
class BenchRun:
    report: BenchReport
    interrupted: bool


class Progress(Protocol):
    def start(self, total: int, done: Sequence[TrialResult]) -> None: ...

    def update(self, spec: TrialSpec, outcome: Outcome) -> None: ...

    def close(self) -> None: ...


def run_bench(plan: BenchPlan, runner: Runner, progress: Progress | None = None) -> BenchRun:
    """Run what --out does not hold yet and write the reports; Ctrl-C ends it with what finished.
    The bench holds --out's lock throughout: a second bench there would clear this one's running
    trials as torn."""
    plan.out.mkdir(parents=True, exist_ok=True)
    with OutLock(plan.out):
        return _run_locked(plan, runner, progress)


def _run_locked(plan: BenchPlan, runner: Runner, progress: Progress | None) -> BenchRun:
    done, todo = resume(plan)
    humans, skipped = human_results(plan)
    results: list[TrialResult] = list(done)
    failed: list[FailedTrial] = []
    finished = 0

    def report() -> BenchReport:
        return BenchReport(
            plan.policies,
            plan.tasks,
            plan.seeds,
            plan.max_steps,
            plan.target,
            plan.baseline,
            tuple(results + humans),
            tuple(failed),
            tuple(skipped),
            len(todo) - finished,
            plan.repeats,
        )

    interrupted = False
    if progress is not None:
        progress.start(len(done) + len(todo), done)
    try:
        for spec, outcome in runner.run(todo) if todo else ():
            finished += 1
            if isinstance(outcome, TrialResult):
                results.append(outcome)
            else:
                failed.append(FailedTrial(spec.policy, spec.task, spec.seed, outcome, str(spec.out)))
            if progress is not None:
                progress.update(spec, outcome)
            write_reports(report(), plan.out, plot=False)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if progress is not None:
            progress.close()
    final = report()
    write_reports(final, plan.out)
    return BenchRun(final, interrupted)


def default_workers(requested: int | None) -> int:
    if requested is not None and requested < 1:
        raise ConfigError(f"--workers {requested}: give at least 1")
    return requested or max(1, os.cpu_count() or 1)
