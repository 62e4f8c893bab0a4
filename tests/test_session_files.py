"""Sessions on a failing disk, with a real limit: a subprocess whose file-size limit
(RLIMIT_FSIZE, as `prlimit --fsize` sets it) makes writes past it fail with EFBIG, as a full disk
would. Nothing is mocked: the writer, the engine and the simulated world run as in a trial."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

from app.records import StopCode
from app.session import load_session

ROOT = Path(__file__).resolve().parents[1]


def run_limited(script: str, folder: Path) -> dict:
    """Run `script` (which prints one JSON line last) in a fresh interpreter."""
    run = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), str(folder)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=240,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


WRITER = """
import json, resource, sys
from pathlib import Path
from app.records import SessionHeader, StepRecord
from app.session import RecordError, SessionWriter

folder = Path(sys.argv[1])
header = SessionHeader(format_version=2, id="w", policy="human", reference_coverage=0.3)
writer = SessionWriter(folder, header)
writer.append_step(StepRecord(step=0, coverage=0.25, relative_coverage=0.8, problem="x" * 200))
assert (folder / "steps.jsonl").stat().st_size > 300
resource.setrlimit(resource.RLIMIT_FSIZE, (300, resource.RLIM_INFINITY))  # full: below both files
errors = []
for step in (1, 2):
    try:
        writer.append_step(StepRecord(step=step, coverage=0.3, relative_coverage=1.0, problem="y" * 200))
    except RecordError as error:
        errors.append(str(error))
try:
    writer.update_header(actors=["human"])
except RecordError as error:
    errors.append(str(error))
resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
writer.append_step(StepRecord(step=1, coverage=0.3, relative_coverage=1.0))
print(json.dumps({"errors": errors}))
"""


def test_a_step_past_the_limit_is_not_half_written_and_nothing_is_written_twice(tmp_path):
    folder = tmp_path / "session"
    result = run_limited(WRITER, folder)
    assert len(result["errors"]) == 3
    assert result["errors"][0].startswith("step 1 could not be recorded: File too large")
    assert "session.json" in result["errors"][2]
    lines = (folder / "steps.jsonl").read_text().splitlines()
    assert [json.loads(line)["step"] for line in lines] == [0, 1]  # no torn line, no second step 1
    session = load_session(folder)
    assert [s.step for s in session.steps] == [0, 1] and not session.truncated
    assert session.header.actors == []  # the refused header rewrite left the old header whole
    assert sorted(p.name for p in folder.iterdir()) == ["frames", "session.json", "steps.jsonl"]


ENGINE = """
import json, resource, sys
from pathlib import Path
from app.engine import TrialEngine
from app.policies import PolicyContext, make_policy
from app.session import RecordError
from robot.sim.rig import open_sim_rig

folder = Path(sys.argv[1])
with open_sim_rig() as rig:
    engine = TrialEngine(rig, sessions_root=folder.parent)
    trial = engine.start_trial("mword", "easy", 0, out=folder)
    action = engine.propose(make_policy("mword", PolicyContext(engine.config.mword, 0, rig)))
    steps_size = (folder / "steps.jsonl").stat().st_size
    resource.setrlimit(resource.RLIMIT_FSIZE, (steps_size + 200, resource.RLIM_INFINITY))
    cloth_before = rig.world.cloth_vertices().tolist()
    try:
        engine.execute(action)
        said = "no error"
    except RecordError as error:
        said = str(error)
    moved = rig.world.cloth_vertices().tolist() != cloth_before
    stop = engine.trial.stop
    try:
        engine.execute(action)
        again = "accepted"
    except Exception as error:
        again = str(error)
    resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    engine.close()
print(json.dumps({"said": said, "moved": moved, "code": stop.code, "detail": stop.detail, "again": again}))
"""


def test_a_push_that_cannot_be_recorded_says_so_stops_the_trial_and_the_outcome_is_kept(tmp_path):
    folder = tmp_path / "trial"
    result = run_limited(ENGINE, folder)
    assert result["moved"]  # the push did happen
    assert result["said"].startswith("the push happened; it could not be recorded")
    assert "the trial is stopped" in result["said"] and "File too large" in result["said"]
    assert result["code"] == StopCode.FAULT and result["detail"] == result["said"]
    assert "the trial has stopped" in result["again"]  # no more motion while nothing can be recorded
    session = load_session(folder)
    assert [s.step for s in session.steps] == [0]  # step 1 is not on record, not half on record
    assert not (folder / "frames" / "0001.jpg").exists()  # nor its picture (the disk refused it too)
    assert session.outcome is not None and session.outcome.stop.code is StopCode.FAULT  # written at close
    assert not list(folder.rglob(".*.tmp"))


FAILED_START = """
import json, resource, sys
from pathlib import Path
from app.engine import TrialEngine
from app.session import RecordError
from robot.sim.rig import open_sim_rig

folder = Path(sys.argv[1])
with open_sim_rig() as rig:
    engine = TrialEngine(rig, sessions_root=folder.parent)
    rig.tasks.load("easy", 0)  # built and cached now if it was not: the limit is for the session
    engine.capture_reference()
    resource.setrlimit(resource.RLIMIT_FSIZE, (300, resource.RLIM_INFINITY))  # less than a header
    try:
        engine.start_trial("mword", "easy", 0, out=folder)
        said = "started"
    except RecordError as error:
        said = str(error)
    resource.setrlimit(resource.RLIMIT_FSIZE, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
    print(json.dumps({"said": said, "trial": engine.trial is not None}))
"""


def test_a_start_that_cannot_write_leaves_no_folder_and_no_trial(tmp_path):
    folder = tmp_path / "start"
    result = run_limited(FAILED_START, folder)
    assert result["said"].startswith(f"could not create the session in {folder}: File too large")
    assert not result["trial"] and not folder.exists()
