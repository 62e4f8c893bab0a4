"""The session record's schema: stop codes, format 2 round trips, a real format-1 session (written by
main at c90136f, committed under tests/fixtures/) that still loads, replays, exports and joins a
bench, and strict reading that names the file and field of every bad value."""

import json
import shutil
from pathlib import Path

import msgspec
import pytest

from app.evaluation.bench import BenchPlan, human_results, resume
from app.evaluation.results import read_result
from app.records import FORMAT_VERSION, Outcome, SessionHeader, Stop, StopCode, StopRuleRecord, v1_stop
from app.replay.export import export_html
from app.replay.steps import render_step, session_config, step_facts
from app.session import SessionError, load_session

V1 = Path(__file__).parent / "fixtures" / "v1-mword-easy-seed0"


def test_stop_codes_serialise_to_exactly_the_documented_strings():
    assert [code.value for code in StopCode] == [
        "flat",
        "step_limit",
        "refused",
        "estop",
        "fault",
        "operator",
        "new_trial",
        "closed",
    ]
    encoded = json.loads(msgspec.json.encode(Stop(StopCode.REFUSED, "out of reach")))
    assert encoded == {"code": "refused", "detail": "out of reach"}


def test_the_format_1_prose_maps_to_codes():
    assert v1_stop("flat: relative coverage 0.996 > 0.99").code is StopCode.FLAT
    assert v1_stop("step limit: 8 of 8 steps taken").code is StopCode.STEP_LIMIT
    assert v1_stop("mword could not act: the push leaves the workspace").code is StopCode.REFUSED
    assert v1_stop("e-stop: the push was interrupted; start a new trial").code is StopCode.ESTOP
    assert v1_stop("ended: a new trial was started").code is StopCode.NEW_TRIAL
    assert v1_stop("stopped by the operator before the stop rule").code is StopCode.CLOSED


def test_a_real_format_1_session_loads_as_format_2():
    session = load_session(V1)
    header = session.header
    assert isinstance(header, SessionHeader) and header.format_version == 1
    assert (header.policy, header.task, header.seed, header.backend) == ("mword", "easy", 0, "sim")
    assert header.config.stop == StopRuleRecord(0.99, 2)
    assert header.participant is None and header.shown_layers is None  # not recorded in format 1
    assert header.outcome.stop.code is StopCode.FLAT and header.outcome.steps == 2
    assert [s.step for s in session.steps] == [0, 1, 2]
    pushed = session.steps[1]
    assert pushed.action.pixels.source == "mword" and pushed.action.metres.distance > 0
    assert pushed.robot.message == "pushed" and pushed.mword.operation_point is not None
    assert not pushed.action.shortened


def test_a_format_1_session_replays_exports_and_joins_a_bench(tmp_path):
    session = load_session(V1)
    config = session_config(session)
    assert config.grid == (12, 12)
    frames = [render_step(session, k, config) for k in range(len(session.steps))]
    assert all(f.image.shape == (720, 720, 3) for f in frames)
    assert "end: flat: relative coverage 0.996" in step_facts(session, 2)
    page = export_html([V1], tmp_path / "v1.html").read_text()
    assert (
        "easy seed 0" in page and "v1-mword-easy-seed0" in page and page.count("data:image/jpeg;base64,") == 3
    )

    result = read_result(V1, "bench")
    assert result.stop.code is StopCode.FLAT and result.steps == 2 and result.reached_step == 2
    out = tmp_path / "bench"
    shutil.copytree(V1, out / "sessions" / "mword-easy-seed0")
    done, todo = resume(BenchPlan(("mword",), ("easy",), (0,), out, max_steps=2))
    assert [r.session for r in done] == [str(out / "sessions" / "mword-easy-seed0")] and todo == []


def header_with(**changes):
    data = json.loads((V1 / "session.json").read_text())
    for path, value in changes.items():
        *parents, leaf = path.split("__")
        target = data
        for key in parents:
            target = target[key]
        target[leaf] = value
    return data


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"reference_coverage": 0}, "$.reference_coverage"),
        ({"reference_coverage": "0.33"}, "$.reference_coverage"),
        ({"config__stop__max_steps": "eight"}, "$.config.stop.max_steps"),
        ({"config": "fast"}, "$.config"),
        ({"config__stop": "never"}, "$.config.stop"),
        ({"camera": "d435"}, "$.camera"),
        ({"camera__intrinsics__width": -720}, "$.camera.intrinsics.width"),
        ({"outcome__steps": 2.5}, "$.outcome.steps"),
        ({"seed": True}, "$.seed"),
    ],
)
def test_a_bad_header_is_one_error_naming_the_file_and_field(tmp_path, changes, named):
    folder = tmp_path / "bad"
    shutil.copytree(V1, folder)
    (folder / "session.json").write_text(json.dumps(header_with(**changes)))
    with pytest.raises(SessionError) as caught:
        load_session(folder)
    message = str(caught.value)
    assert str(folder / "session.json") in message and named in message and "\n" not in message


def test_deeply_nested_json_and_bad_versions_are_one_error(tmp_path):
    folder = tmp_path / "deep"
    shutil.copytree(V1, folder)
    (folder / "session.json").write_text(
        '{"format_version": 2, "config": ' + "[" * 100_000 + "]" * 100_000 + "}"
    )
    with pytest.raises(SessionError, match="nested too deeply"):
        load_session(folder)
    (folder / "session.json").write_text(json.dumps({**header_with(), "format_version": 3}))
    with pytest.raises(SessionError, match=r"format_version 3 is not one this version reads \(1 or 2\)"):
        load_session(folder)
    (folder / "steps.jsonl").write_text('{"step": 0, "coverage": 1.5, "relative_coverage": null}\n')
    (folder / "session.json").write_text(json.dumps(header_with()))
    with pytest.raises(SessionError, match=r"steps.jsonl:1: .*\$\.coverage"):
        load_session(folder)


def test_the_bench_skips_a_bad_console_session_with_one_line_and_keeps_the_rest(tmp_path):
    humans = tmp_path / "humans"
    shutil.copytree(V1, humans / "good")
    good = header_with(policy="human")
    (humans / "good" / "session.json").write_text(json.dumps(good))
    shutil.copytree(V1, humans / "bad")
    (humans / "bad" / "session.json").write_text(json.dumps({**good, "reference_coverage": 0}))
    plan = BenchPlan(("mword",), ("easy",), (0,), tmp_path / "out", max_steps=2, human_root=humans)
    arms, skipped = human_results(plan)
    assert [Path(a.session).name for a in arms] == ["good"]
    assert [Path(s.session).name for s in skipped] == ["bad"] and "$.reference_coverage" in skipped[0].reason


def test_format_2_round_trips_every_field(tmp_path):
    session = load_session(V1)
    outcome = session.header.outcome
    upgraded = msgspec.structs.replace(
        session.header, format_version=FORMAT_VERSION, participant="B", shown_layers=[], condition="human"
    )
    again = msgspec.json.decode(msgspec.json.encode(upgraded), type=SessionHeader)
    assert again == upgraded and isinstance(again.outcome, Outcome) and again.outcome == outcome
