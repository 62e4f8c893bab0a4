"""The `mword` command line. Each subcommand's handler turns known errors into one clear line."""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from perception import HsvBounds, MwordConfig, PerceptionError, analyze, draw_overlay
from perception.errors import USER_ERRORS, ConfigError
from perception.segmentation import parse_hsv
from robot.image_files import read_image, write_image
from robot.tasks import TASKS

from .evaluation.seeds import DEFAULT_BENCH_SEEDS
from .profiles import PROFILES, Profile, load_profile
from .thesis import MAX_STEPS

if TYPE_CHECKING:
    from .console import Console
    from .engine import Ticket


def _profile(args: argparse.Namespace) -> Profile:
    """--mword-config's profile, or the defaults (named "default")."""
    return Profile("default", MwordConfig()) if args.mword_config is None else load_profile(args.mword_config)


def _mword_config(args: argparse.Namespace) -> MwordConfig:
    """analyze's settings: the profile, then the flags given on top of it."""
    if (args.hsv_lo is None) != (args.hsv_hi is None):
        raise PerceptionError("give both --hsv-lo and --hsv-hi, or neither for automatic segmentation")
    config = _profile(args).mword
    if args.hsv_lo is not None:
        config = dataclasses.replace(config, hsv=HsvBounds(parse_hsv(args.hsv_lo), parse_hsv(args.hsv_hi)))
    if args.grid is not None:
        config = dataclasses.replace(config, grid=(args.grid, args.grid))
    if args.orientations is not None:
        gabor = dataclasses.replace(config.gabor, orientations=args.orientations)
        config = dataclasses.replace(config, gabor=gabor)
    return config


def cmd_analyze(args: argparse.Namespace) -> int:
    config = _mword_config(args)
    image = read_image(args.image)
    result = analyze(image, config)
    if args.overlay:
        from perception import as_bgr

        write_image(args.overlay, draw_overlay(as_bgr(image), result))
    print(json.dumps(result.to_dict(include_mask=False)))
    return 0


def cmd_trial(args: argparse.Namespace) -> int:
    from .evaluation.trials import TrialSpec, run_trial

    profile = _profile(args)
    spec = TrialSpec(
        args.policy,
        args.task,
        args.seed,
        args.max_steps,
        Path(args.out) if args.out else None,
        Path(args.sessions),
        profile.mword,
        profile.name,
    )
    summary = run_trial(
        spec,
        on_step=lambda r: print(
            f"step {r.step}: coverage {r.coverage:.4f} rC {r.relative_coverage:.3f}", file=sys.stderr
        ),
    )
    print(json.dumps(summary))
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _stop_on_sigterm() -> None:
    """A stop from a service manager or `kill` ends the command like Ctrl-C: the same cleanup runs
    (for `serve`, the open trial's outcome is written), instead of the process just vanishing."""
    signal.signal(signal.SIGTERM, _interrupt)


def _serve_until_interrupted(announce: Callable[[], None], *closers: Callable[[], None]) -> int:
    """Say where the server is, keep it alive until Ctrl-C (or SIGTERM), then close everything in
    order. The address is printed inside the wait, so a stop that follows it at once still closes."""
    try:
        announce()
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        for close in closers:
            close()
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from robot.backends import open_rig
    from robot.live import with_live_camera
    from robot.rig import RigRequest

    from .console import Console, access_token
    from .console.gate import check_port_free
    from .engine import TrialConfig, TrialEngine

    token = access_token(args.host, args.allow_remote)
    profile = _profile(args)  # a bad profile is one line before anything starts
    study = None
    if args.study:
        from .console.study_walk import StudyWalk
        from .study import load_plan

        study = StudyWalk(load_plan(Path(args.study)), Path(args.study))  # a bad plan: before any work
    check_port_free(args.host, args.port)  # before building the world, not after
    _stop_on_sigterm()
    request = RigRequest(args.backend, args.camera, args.robot_host, args.robot_config, args.calibration)
    rig, live = with_live_camera(open_rig(request, lambda line: print(line, file=sys.stderr)))
    engine = TrialEngine(rig, TrialConfig(mword=profile.mword, profile=profile.name), Path(args.sessions))
    try:
        engine.observe()  # (sim) the flat cloth until the task is built, in the background
        console = Console(
            engine,
            live,
            args.host,
            args.port,
            args.task,
            args.seed,
            token=token,
            study=study,
            profiles=Path(args.profiles_dir),
        )
    except BaseException:
        engine.close()
        rig.close()
        raise
    port = console.server.get_port()

    def announce() -> None:
        _announce("mword console", args.host, port, token, f" ({rig.name})")
        if rig.tasks is not None:
            _build_in_background(console, args.task, args.seed)

    return _serve_until_interrupted(announce, engine.abandon_build, console.stop, engine.close, rig.close)


def _build_in_background(console: Console, task: str, seed: int) -> None:
    """Load the first task on the console's worker, after the address is printed: a first build
    takes 17–140 s, and its steps are shown on every page's status and here, one line each."""
    from .engine import BuildAbandoned

    engine = console.engine
    engine.build_listeners.append(lambda progress: print(progress.line(), file=sys.stderr, flush=True))
    began = time.monotonic()

    def work(ticket: Ticket) -> None:
        try:
            engine.load_task(task, seed, ticket)
        except BuildAbandoned:
            return
        except USER_ERRORS as error:
            line = f"could not load {task} seed {seed}: {error}"
        else:
            line = f"task ready: {task} seed {seed} ({time.monotonic() - began:.0f} s)"
        print(line, file=sys.stderr, flush=True)
        console.report_all(line)

    console.worker.submit("building the task", work, None)


def _announce(what: str, host: str, port: int, token: str | None, detail: str = "") -> None:
    from .console import page_url

    if token is not None:
        print(
            f"WARNING: serving on {host}, not loopback: anyone on that network who has this URL can "
            "drive the robot. Share it only with the operators.",
            file=sys.stderr,
        )
    print(f"{what} on {page_url(host, port, token)}{detail}; Ctrl-C to stop", file=sys.stderr, flush=True)


def cmd_bench(args: argparse.Namespace) -> int:
    from .evaluation.bench import BenchPlan, default_workers, run_bench
    from .evaluation.progress import ProgressBar
    from .evaluation.runners import LocalRunner, RayRunner

    plan = BenchPlan.parse(
        args.policies,
        args.tasks,
        args.seeds,
        Path(args.out),
        args.max_steps,
        args.baseline,
        Path(args.sessions),
        _profile(args),
        args.repeats,
    )
    workers = default_workers(args.workers)
    # A stop from a job scheduler or `kill` ends the bench like Ctrl-C: the queue is cancelled and the
    # worker processes are stopped, instead of orphans finishing trials into a folder nobody reads.
    _stop_on_sigterm()
    if args.ray is not False:
        _require_ray()
        runner: LocalRunner | RayRunner = RayRunner(args.ray, workers)
    else:
        runner = LocalRunner(workers)
    run = run_bench(plan, runner, ProgressBar())
    report, out = run.report, plan.out
    print((out / "results.md").read_text(encoding="utf-8"), end="")
    print(
        json.dumps(
            {
                "results": str(out / "results.csv"),
                "table": str(out / "results.md"),
                "plot": str(out / "coverage.png"),
                "trials": len(report.results),
                "failed": len(report.failed),
                "skipped": len(report.skipped),
                "not_run": report.pending,
            }
        )
    )
    if run.interrupted:
        print(
            f"mword bench: interrupted; {report.pending} trial(s) not run — rerun with --out {out} to finish",
            file=sys.stderr,
        )
        return 130
    if report.failed:
        print(
            f"mword bench: {len(report.failed)} trial(s) failed (listed in results.md); rerun with --out "
            f"{out} to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


def _require_ray() -> None:
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'mword-console[cluster]'") from None


def cmd_report(args: argparse.Namespace) -> int:
    from .evaluation.collect import collect_sessions
    from .evaluation.table_one import skipped_lines, write_table

    roots = [Path(folder) for folder in args.sessions]
    missing = [str(root) for root in roots if not root.is_dir()]
    if missing:
        raise ConfigError(f"{', '.join(missing)}: no such folder; give folders that hold sessions")
    collected = collect_sessions(roots, source="session")
    for line in skipped_lines(collected.skipped):
        print(f"mword report: {line}", file=sys.stderr)
    table, trials = write_table(collected, roots, Path(args.out))
    print(table.read_text(encoding="utf-8"), end="")
    print(
        json.dumps(
            {
                "table": str(table),
                "trials": str(trials),
                "counted": len(collected.results),
                "incomplete": len(collected.incomplete),
                "skipped": len(collected.skipped),
            }
        )
    )
    return 0


def cmd_study_plan(args: argparse.Namespace) -> int:
    from .study import StudyDesign, write_plan

    design = StudyDesign.parse(args.participants, args.tasks, args.seeds, args.arms, args.repeats)
    plan = design.plan()
    out = Path(args.out)
    write_plan(plan, out)
    first = {p: next(t.arm for t in plan.trials if t.participant == p) for p in plan.participants}
    print(
        json.dumps(
            {
                "plan": str(out),
                "trials": len(plan.trials),
                "participants": len(plan.participants),
                "first_arm": first,
            }
        )
    )
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from .console import access_token
    from .replay import ReplayViewer, export_html

    folders = [Path(folder) for folder in args.sessions]
    if args.export:
        print(export_html(folders, Path(args.export)))
        return 0
    token = access_token(args.host, args.allow_remote)
    _stop_on_sigterm()
    viewer = ReplayViewer(folders, args.host, args.port, token)
    return _serve_until_interrupted(
        lambda: _announce("replay", args.host, viewer.server.get_port(), token), viewer.stop
    )


def cmd_calibrate(args: argparse.Namespace) -> int:
    from robot.calibration import Chessboard

    from .calibrate import calibrate_folder, capture_views, check_orbit, report

    board = Chessboard.parse(args.board, args.square)
    folder = Path(args.from_dir) if args.from_dir else Path(args.save_views)
    if not args.from_dir:
        check_orbit(args.views, args.tilt)
        from robot.franka import FrankaConfig, FrankaRobot
        from robot.realsense import RealSenseCamera

        config = FrankaConfig.load(args.robot_config) if args.robot_config else FrankaConfig()
        if args.robot_host:
            config = FrankaConfig(**{**config.to_dict(), "hostname": args.robot_host})
        camera = RealSenseCamera()
        arm = FrankaRobot(config)
        try:
            arm.home()
            capture_views(arm, camera, folder, args.views, args.tilt)
        finally:
            camera.close()
            arm.close()
    intrinsics, result = calibrate_folder(folder, board, args.method, Path(args.out))
    print(report(result, intrinsics))
    print(f"wrote {args.out}")
    return 0


def _add_host_arguments(p: argparse.ArgumentParser, port: int) -> None:
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback only)")
    p.add_argument("--port", type=int, default=port, help=f"port (default {port}); a busy port is an error")
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a non-loopback --host: anyone on that network with the printed URL can act",
    )


def _profile_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--mword-config",
        metavar="FILE",
        help="perception profile: a (partial) MwordConfig as JSON, e.g. static/profiles/d435-1280x720.json",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mword", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = commands.add_parser("analyze", help="run mWORD on one image and print the result as JSON")
    p.add_argument("image", help="top-down cloth image (PNG, JPEG, ...)")
    p.add_argument(
        "--overlay", metavar="OUT.png", help="also write the image with arrows, heatmap and action"
    )
    p.add_argument("--hsv-lo", metavar="H,S,V", help="lower HSV bound (OpenCV ranges: H 0-179)")
    p.add_argument("--hsv-hi", metavar="H,S,V", help="upper HSV bound")
    p.add_argument("--grid", type=int, metavar="N", help="N×N blocks (default: the profile's, 12×12)")
    p.add_argument(
        "--orientations", type=int, metavar="N", help="Gabor orientations (default: the profile's, 8)"
    )
    _profile_option(p)
    p.set_defaults(handler=cmd_analyze)

    from .policies import available_policies

    p = commands.add_parser("trial", help="run one whole trial headless and write its session")
    p.add_argument("--backend", default="sim", choices=["sim"], help="only the simulated world runs headless")
    p.add_argument("--policy", default="mword", choices=sorted(available_policies()))
    p.add_argument("--task", default="easy", choices=list(TASKS))
    p.add_argument("--seed", type=int, default=0, help="task seed, ≥ 0 (default 0)")
    p.add_argument("--max-steps", type=int, default=MAX_STEPS, help=f"step budget (default {MAX_STEPS})")
    p.add_argument("--out", metavar="DIR", help="session folder (default sessions/<id>/)")
    p.add_argument("--sessions", default="sessions", metavar="DIR", help=argparse.SUPPRESS)
    _profile_option(p)
    p.set_defaults(handler=cmd_trial)

    p = commands.add_parser("serve", help="start the browser console (simulated world when no hardware)")
    p.add_argument("--backend", default="sim", choices=["sim", "franka"])
    p.add_argument(
        "--camera", default="sim", metavar="sim|realsense|PATH", help="camera, or a folder/recording to play"
    )
    p.add_argument(
        "--robot-host", default=None, metavar="HOST", help="Franka FCI hostname (with --backend franka)"
    )
    p.add_argument(
        "--robot-config", default=None, metavar="FILE", help="Franka config JSON (workspace, speeds, ...)"
    )
    p.add_argument(
        "--calibration", default=None, metavar="FILE", help="hand-eye calibration from mword calibrate"
    )
    _add_host_arguments(p, 8080)
    p.add_argument("--task", default="easy", choices=list(TASKS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sessions", default="sessions", metavar="DIR", help="where sessions are written")
    _profile_option(p)
    p.add_argument(
        "--profiles-dir",
        default=str(PROFILES),
        metavar="DIR",
        help="where the console's tuning panel saves and loads profiles (default: static/profiles)",
    )
    p.add_argument(
        "--study",
        metavar="STUDY.json",
        help="walk a plan from mword study plan; progress is kept beside it, so a restart resumes",
    )
    p.set_defaults(handler=cmd_serve)

    p = commands.add_parser("bench", help="policies × tasks × seeds headless, paired statistics, Table I")
    names = ",".join(name for name in available_policies() if name != "human")
    p.add_argument(
        "--policies",
        default="mword,outward-random,random",
        help=f"comma-separated of {names} (default mword,outward-random,random)",
    )
    p.add_argument("--tasks", default="easy,hard", help="comma-separated (default easy,hard)")
    p.add_argument(
        "--seeds",
        default=DEFAULT_BENCH_SEEDS,
        help=f"range (default {DEFAULT_BENCH_SEEDS}, evaluation seeds) or list 0,3,5; 0-999: development",
    )
    p.add_argument(
        "--max-steps", type=int, default=MAX_STEPS, help=f"step budget per trial (default {MAX_STEPS})"
    )
    p.add_argument(
        "--baseline",
        default="outward-random",
        help="compare the others with it (default outward-random, the strongest image-only baseline)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel trials (default: cores; with --ray ADDRESS the cluster decides)",
    )
    p.add_argument(
        "--ray",
        nargs="?",
        const=None,
        default=False,
        metavar="ADDRESS",
        help="run the trials as Ray tasks: a local Ray instance, or the cluster at ADDRESS",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        metavar="K",
        help="runs of each stochastic policy (random, outward-random) per task and seed, paired on their "
        "mean (default 1)",
    )
    p.add_argument("--out", default="out/bench", metavar="DIR", help="results; a rerun resumes the rest")
    p.add_argument("--sessions", default="sessions", metavar="DIR", help="human sessions to join")
    _profile_option(p)
    p.set_defaults(handler=cmd_bench)

    p = commands.add_parser(
        "report", help="Table I from any sessions (sim or robot, console or bench), beside the thesis's"
    )
    p.add_argument("sessions", nargs="+", metavar="SESSIONS_DIR", help="folders searched for sessions")
    p.add_argument("--out", default="out/report", metavar="DIR", help="where table1.md and trials.csv go")
    p.set_defaults(handler=cmd_report)

    study = commands.add_parser("study", help="plan a counterbalanced human vs policy study")
    study_commands = study.add_subparsers(dest="study_command", required=True, metavar="STUDY_COMMAND")
    p = study_commands.add_parser(
        "plan",
        help="every participant × task × seed × arm, each arm first equally often (Latin square, ABBA)",
    )
    p.add_argument("--participants", required=True, metavar="A,B,C,D", help="participant labels")
    p.add_argument("--tasks", default="easy,hard", help="comma-separated (default easy,hard)")
    p.add_argument("--seeds", required=True, help="range 1000-1001 or list 1000,1001 (evaluation seeds)")
    p.add_argument(
        "--arms", default="human,mword", help="human, human-assisted and/or policies (default human,mword)"
    )
    p.add_argument("--repeats", type=int, default=1, metavar="R", help="replicates per task and seed")
    p.add_argument("--out", default="study.json", metavar="FILE", help="the plan (default study.json)")
    p.set_defaults(handler=cmd_study_plan)

    p = commands.add_parser(
        "replay", help="scrub through saved sessions side by side, or export them to HTML"
    )
    p.add_argument("sessions", nargs="+", metavar="SESSION", help="session folder(s)")
    p.add_argument(
        "--export", metavar="OUT.html", help="write one self-contained HTML file instead of serving"
    )
    _add_host_arguments(p, 8081)
    p.set_defaults(handler=cmd_replay)

    from robot.calibration import METHODS

    p = commands.add_parser("calibrate", help="eye-in-hand hand-eye calibration with a chessboard")
    p.add_argument(
        "--from", dest="from_dir", metavar="DIR", help="saved views: images + poses.json (no robot needed)"
    )
    p.add_argument("--robot-host", default=None, metavar="HOST", help="capture with the Franka at HOST")
    p.add_argument("--robot-config", default=None, metavar="FILE")
    p.add_argument("--views", type=int, default=12, help="poses to capture (default 12)")
    p.add_argument("--tilt", type=float, default=20.0, help="tilt between views in degrees (default 20)")
    p.add_argument(
        "--save-views", default="out/calibration-views", metavar="DIR", help="where captured views go"
    )
    p.add_argument("--board", default="9x6", help="inner corners COLUMNSxROWS (default 9x6)")
    p.add_argument("--square", type=float, default=0.025, help="square size in metres (default 0.025)")
    p.add_argument("--method", default="park", choices=sorted(METHODS))
    p.add_argument("--out", default="static/calibration.json", metavar="FILE")
    p.set_defaults(handler=cmd_calibrate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except USER_ERRORS as error:
        print(f"mword {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
