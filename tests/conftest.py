"""Shared fixtures, and MuJoCo's headless GL backend chosen before any test module imports mujoco."""

import os

import pytest

from robot.sim.gl import choose_gl_backend


def pytest_configure(config):
    choose_gl_backend()  # mujoco reads MUJOCO_GL once, at its import


@pytest.fixture(scope="session", autouse=True)
def sim_cache(tmp_path_factory):
    """One task-state cache per test run, so tests share built tasks but never a stale one."""
    path = tmp_path_factory.mktemp("sim-cache")
    os.environ["MWORD_CACHE"] = str(path)
    return path


@pytest.fixture(scope="module")
def browser():
    """A real headless Chromium (Debian's) per test module, driven by Playwright. Per module, not
    per run: pages a module leaves open keep rendering (software WebGL) and retrying their closed
    server, and starved the next module's first frames."""
    from playwright.sync_api import sync_playwright

    from tests.headless import CHROMIUM, FLAGS

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield browser
        browser.close()
