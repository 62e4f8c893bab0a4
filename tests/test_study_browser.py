"""`mword serve --study` in real headless Chromium: two participants walk a 2-trial plan — a blind
human arm ended with Done, then (after the server is restarted and resumes from the progress kept
beside the plan) a policy arm on Auto-run — each started exactly as planned."""

import json

import numpy as np
from playwright.sync_api import expect

from app.console.study_walk import StudyWalk, progress_path
from app.session import load_session
from app.study import PlannedTrial, StudyPlan, load_plan, write_plan
from tests.headless import wait_for

from .browser import sim_console
from .test_console_browser import click_until, open_page, take_control

START_NEXT = "Start next study trial"


def progress(plan_path):
    path = progress_path(plan_path)
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []


def test_two_participants_walk_a_two_trial_plan_across_a_restart(browser, tmp_path):
    plan_path = tmp_path / "study" / "study.json"
    write_plan(
        StudyPlan([PlannedTrial(1, "A", "easy", 0, "human", 1), PlannedTrial(2, "B", "easy", 0, "mword", 1)]),
        plan_path,
    )
    sessions = tmp_path / "sessions"
    with sim_console(sessions, "mword", 2, StudyWalk(load_plan(plan_path), plan_path)) as console:
        page, client = open_page(browser, console)
        take_control(page, console, client)
        page.get_by_role("button", name=START_NEXT).click()  # participant A: the dropdown's first
        wait_for(
            lambda: console.engine.trial is not None and not console.engine.busy, timeout=90, what="trial 1"
        )
        expect(
            page.locator("strong", has_text="trial 1 of 2 · participant A · easy seed 0 · arm human")
        ).to_be_visible(timeout=30_000)
        expect(page.locator("strong", has_text="You are participant A")).to_be_visible(timeout=30_000)
        result = console.engine.last.result
        # a toast over the image takes a click, as it would a person's: click again (click_until)
        click_until(
            page, console, client, result.operation_point, lambda: console.state.pending, "the first click"
        )
        page.wait_for_timeout(200)  # the browser forwards node clicks at most every 50 ms
        second = tuple(np.add(result.operation_point, np.multiply(result.stretch_direction, 60)))
        click_until(page, console, client, second, lambda: console.state.planned, "the plan")
        page.get_by_role("button", name="Execute").click()
        wait_for(
            lambda: console.engine.trial.steps == 1 and not console.engine.busy, timeout=60, what="the push"
        )
        page.get_by_role("button", name="Done (end this trial)").click()
        wait_for(lambda: len(progress(plan_path)) == 1, timeout=30, what="trial 1 marked done")
        first = load_session(progress(plan_path)[0]["session"])
        assert (first.header.participant, first.header.condition, first.header.shown_layers) == (
            "A",
            "human",
            [],
        )
        assert (first.header.task, first.header.seed, first.header.replicate) == ("easy", 0, 1)
        assert first.outcome.stop.code == "operator" and first.steps[1].think_s > 0
        page.close()

    # the server restarts: it reads the progress beside the plan and resumes with trial 2
    with sim_console(sessions, "human", 2, StudyWalk(load_plan(plan_path), plan_path)) as console:
        assert console.study.next_for("A") is None and console.study.next_for("B").index == 2
        page, client = open_page(browser, console)
        take_control(page, console, client)
        expect(page.locator("strong", has_text="study: 1 of 2 trials done")).to_be_visible(timeout=30_000)
        page.get_by_label("Study participant").click()
        page.get_by_role("option", name="B", exact=True).click()
        page.get_by_role("button", name=START_NEXT).click()
        wait_for(lambda: len(progress(plan_path)) == 2, timeout=180, what="trial 2 auto-run and marked")
        second = load_session(progress(plan_path)[1]["session"])
        assert (second.header.participant, second.header.policy, second.header.condition) == (
            "B",
            "mword",
            "mword",
        )
        assert second.outcome.stop.code in ("flat", "step_limit")
        assert second.steps[0].coverage == first.steps[0].coverage  # the identical initial state
        expect(page.locator("strong", has_text="study: 2 of 2 trials done")).to_be_visible(timeout=30_000)
        page.close()
