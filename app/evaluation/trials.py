"""The one headless trial: `mword trial` runs it in the foreground, `mword bench` in worker processes
or as Ray tasks. Keeping it one function is what makes a bench trial and a CLI trial the same
thing, and a Ray run equal to a local one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from perception import MwordConfig
from perception.errors import ConfigError
from robot.tasks import TASKS

from ..thesis import MAX_STEPS

if TYPE_CHECKING:
    from ..session import StepRecord


@dataclass(frozen=True)
class TrialSpec:
    """What one trial is: who acts, on which task and seed, for how many steps, written where."""

    policy: str
    task: str
    seed: int
    max_steps: int = MAX_STEPS
    out: Path | None = None  # the session folder; None: a new one under sessions_root
    sessions_root: Path = Path("sessions")
    mword: MwordConfig = MwordConfig()  # the perception profile's settings
    profile: str = "default"  # its name, recorded in the session
    replicate: int | None = None  # which run of a stochastic policy on the seed (None: the only one)

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"task {self.task!r}: choose one of {', '.join(TASKS)}")
        if self.seed < 0:
            raise ConfigError(f"seed {self.seed}: seeds are whole numbers ≥ 0")
        if self.max_steps < 1:
            raise ConfigError(f"max steps {self.max_steps}: a trial needs at least 1 step")
        if self.replicate is not None and self.replicate < 1:
            raise ConfigError(f"replicate {self.replicate}: replicates count from 1")


def run_trial(spec: TrialSpec, on_step: Callable[[StepRecord], None] | None = None) -> dict[str, Any]:
    """Run one whole trial on the simulated world and return the engine's summary
    (docs/ARCHITECTURE.md, "Commands")."""
    from robot.sim.rig import open_sim_rig

    from ..engine import StopRule, TrialConfig, TrialEngine
    from ..policies import policy_factory
    from ..records import TrialLabels

    config = TrialConfig(spec.mword, StopRule(max_steps=spec.max_steps), profile=spec.profile)
    factory = policy_factory(spec.policy)  # an unknown name is refused before any session exists
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, config, spec.sessions_root)
        try:
            labels = TrialLabels(replicate=spec.replicate)
            engine.start_trial(factory.name, spec.task, spec.seed, spec.out, labels=labels)
            # built on the trial's own settings: a stretch in metres is in this camera's pixels now
            policy = factory(engine.policy_context(spec.seed))
            engine.run_policy(policy, on_step=on_step)
            return engine.summary()
        finally:
            engine.close()
