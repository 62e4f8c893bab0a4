"""The thesis's stop criterion is written once (app/thesis.py) and every default follows it."""

import argparse
import dataclasses

from app import cli, thesis
from app.engine import StopRule, TrialConfig
from app.evaluation.bench import BenchPlan
from app.evaluation.results import DEFAULT_TARGET, recorded_stop_rule
from app.evaluation.trials import TrialSpec
from app.records import SessionHeader


def test_the_stop_rule_is_the_thesiss():
    """Qiu 2022, §IV: "either the relative coverage is greater than 99%, or the number of steps is
    greater than 8"."""
    assert (thesis.TARGET_RELATIVE_COVERAGE, thesis.MAX_STEPS) == (0.99, 8)


def default(cls: type, name: str) -> object:
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


def parser_defaults(command: str) -> dict[str, object]:
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a.default for a in commands.choices[command]._actions}


def test_every_default_follows_the_one_stop_rule():
    target, budget = thesis.TARGET_RELATIVE_COVERAGE, thesis.MAX_STEPS
    assert StopRule() == StopRule(target, budget) == TrialConfig().stop
    assert default(TrialSpec, "max_steps") == budget and default(BenchPlan, "max_steps") == budget
    assert parser_defaults("trial")["max_steps"] == budget and parser_defaults("bench")["max_steps"] == budget
    bare = SessionHeader(format_version=2, id="x", policy="human", reference_coverage=0.3)
    assert DEFAULT_TARGET == target and recorded_stop_rule(bare) == (target, None)
