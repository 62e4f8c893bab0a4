"""Shared fixtures. Importing `robot` first picks the headless GL backend before mujoco loads."""

import os

import pytest

import robot  # noqa: F401  (side effect: MUJOCO_GL)


@pytest.fixture(scope="session", autouse=True)
def sim_cache(tmp_path_factory):
    """One task-state cache per test run, so tests share built tasks but never a stale one."""
    path = tmp_path_factory.mktemp("sim-cache")
    os.environ["MWORD_CACHE"] = str(path)
    return path


@pytest.fixture(scope="session")
def browser():
    """One real headless Chromium (Debian's) for the browser tests, driven by Playwright."""
    from playwright.sync_api import sync_playwright

    from .browser import CHROMIUM, FLAGS

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield browser
        browser.close()
