"""`drivelab reproduce`: the paper's study end to end, and its report.

demos -> GP fit -> trainings -> evaluations -> generalization -> DIR/report.html,
DIR/report.json, DIR/*.png. Through the service when one runs (`--api URL`, or
`DRIVELAB_API_URL`, or a service answering on the default http://127.0.0.1:8000), so the
dashboard shows every job live; in this process otherwise (or with `--local`).
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from workers.errors import UserError

DEFAULT_OUT = Path("out/reproduce")


def register(subparsers: Any) -> None:
    from workers.reproduce.profiles import PROFILES

    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's whole study (demos, GP fits, trainings, evaluations, "
        "generalization) and write a report",
        description=(
            "Run the study of a profile and write DIR/report.html, DIR/report.json and the "
            "figures. `quick` is a small version end to end (minutes); `paper` is the full "
            "study (about 10 hours alone on 2 cores, README; run again, it goes on where it "
            "stopped). Through the service when one is running (jobs on the dashboard), "
            "in-process otherwise."
        ),
    )
    p.add_argument(
        "--profile", choices=sorted(PROFILES), default="quick", help="which study (default quick)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        help=f"report folder (default {DEFAULT_OUT}); work files in DIR/work/",
    )
    p.add_argument(
        "--api",
        default=None,
        metavar="URL",
        help="the service to queue the jobs on (default: DRIVELAB_API_URL, else "
        "http://127.0.0.1:8000 if it answers)",
    )
    p.add_argument(
        "--token",
        default=None,
        help="admin token (default: DRIVELAB_ADMIN_TOKEN, else $DRIVELAB_HOME/admin_token)",
    )
    p.add_argument(
        "--local", action="store_true", help="run in this process even when a service is running"
    )
    p.add_argument(
        "--plan",
        action="store_true",
        help="print the plan (trainings, evaluations, what is skipped) and exit",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="write the report again from DIR/results.json (no driving)",
    )
    p.add_argument(
        "--redo",
        choices=["generalize"],
        default=None,
        metavar="STAGE",
        help="drive this stage again (generalize) with DIR/results.json's trainings, here, and "
        "write the report (after its measures changed; the checkpoints must still exist)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="start over even if DIR holds a stopped study (by default the same command "
        "goes on with it: finished trainings and drives are kept)",
    )
    p.add_argument(
        "--no-publish",
        action="store_true",
        help="do not copy the report to $DRIVELAB_HOME/reports/ (the dashboard's list)",
    )
    p.add_argument(
        "--trained",
        action="append",
        default=[],
        metavar="ID=CHECKPOINT",
        help="use this checkpoint as the study's training ID instead of training it (e.g. "
        "stochastic-s1=out/bench/agent.pt; repeat per training; the ids: --plan). Runs in "
        "this process",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="drive the evaluations in this many processes side by side (default 1)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print one JSON object (paths, claims)")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    from workers.reproduce import progress, publish, resume, service
    from workers.reproduce.estimate import estimate
    from workers.reproduce.plan import build_plan
    from workers.reproduce.profiles import PAPER, get_profile
    from workers.reproduce.report import write_report
    from workers.reproduce.results import RESULTS_FILE, StudyResults
    from workers.reproduce.runner import run_study

    profile = get_profile(args.profile)
    plan = build_plan(profile)
    if args.plan:
        print(json.dumps(plan.to_dict(), indent=1))
        return 0
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; name a folder")
    command = (
        shlex.join(["drivelab", *sys.argv[1:]])
        if sys.argv[1:2] == ["reproduce"]
        else (f"drivelab reproduce --profile {profile.name} --out {out}")
    )
    if args.report_only or args.redo:
        if args.report_only and args.redo:
            raise UserError("give --report-only (no driving) or --redo STAGE, not both")
        if not (out / RESULTS_FILE).is_file():
            raise UserError(f"{out / RESULTS_FILE} does not exist: run the study first")
        results = StudyResults.load(out)
        profile = get_profile(results.profile["name"])  # the study's own, not --profile
        command = results.command or f"drivelab reproduce --profile {profile.name} --out {out}"
        if args.redo:
            redo_stage(results, out, args.redo, args.jobs, args.no_progress)
            results.save(out)
    else:
        from workers.reproduce.trained import given_trainings, parse_trained

        bars = progress.silent if args.no_progress else progress.tqdm_bars
        given = given_trainings(plan, parse_trained(args.trained))
        previous = None if args.fresh else resume.load_progress(out / "work")
        if previous is not None:
            resume.check_resumable(previous, plan, given, out)
            print(f"drivelab reproduce: {resume.describe(previous, plan)}", file=sys.stderr)
        # A given checkpoint is a file here, which the service's workers cannot read; a
        # stopped study goes on where its work files are.
        local = args.local or bool(given) or previous is not None
        target = None if local else service.discover(args.api, args.token)
        progress_dir = resume.progress_dir(out / "work")

        def save_progress(r: StudyResults) -> None:
            r.command = command
            r.save(progress_dir)

        persist: Callable[[StudyResults], None] | None = None
        if target is None:
            from workers.reproduce.local import LocalExecutor

            executor: Any = LocalExecutor(
                plan, out / "work", bars, given, args.jobs, resuming=previous is not None
            )
            persist = save_progress
        else:
            if args.jobs != 1:
                raise UserError("--jobs is for the local run; the service's workers share "
                                "its jobs themselves (add --local to drive here)")  # fmt: skip
            executor = service.ServiceExecutor(plan, target, bars, out / "work")
        print(
            f"drivelab reproduce: profile {profile.name}, executor {executor.name}, "
            f"{len(plan.runnable_trainings())} trainings, "
            f"{len(plan.runnable_evaluations())} evaluations",
            file=sys.stderr,
        )
        results = run_study(plan, executor, previous, persist)
        results.command = command
        results.save(out)
        # The study is whole: the same command runs it anew from now on.
        shutil.rmtree(progress_dir, ignore_errors=True)
    est = estimate(results, build_plan(PAPER)) if profile.name != PAPER.name else None
    doc = write_report(results, out, command, est)
    published = None if args.no_publish else publish.publish(out)
    html_path = out / "report.html"
    if args.json:
        print(
            json.dumps(
                {
                    "report": str(html_path),
                    "json": str(out / "report.json"),
                    "published": str(published) if published else None,
                    "seconds": doc["total_seconds"],
                    "claims": doc["claims"],
                }
            )
        )
    else:
        measured = sum(c["status"] == "measured" for c in doc["claims"])
        print(
            f"report {html_path} ({measured}/{len(doc['claims'])} claims measured, "
            f"{doc['total_seconds']:.0f} s)"
            + (f"; on the dashboard: {published}" if published else "")
        )
    return 0


def redo_stage(results: Any, out: Path, stage: str, jobs: int, no_progress: bool) -> None:
    """Drive `stage` of a finished study again, locally, with its own trainings, in place of
    that stage's stored evaluations; the notes say when and why the numbers are newer."""
    import datetime
    import time

    from workers.reproduce import progress
    from workers.reproduce.local import LocalExecutor
    from workers.reproduce.plan import build_plan
    from workers.reproduce.profiles import Profile

    plan = build_plan(Profile.from_dict(results.profile))  # the study's own sizes
    missing = sorted(
        t.id for t in plan.runnable_trainings()
        if t.id in results.trainings and results.trainings[t.id].checkpoint
        and not Path(results.trainings[t.id].checkpoint).is_file()
    )  # fmt: skip
    if missing:
        raise UserError(
            f"--redo {stage}: the checkpoints of {missing} are not found from {Path.cwd()} "
            "(a relative path is read from where the command runs); run from the study's "
            "folder, or run the study again"
        )
    bars = progress.silent if no_progress else progress.tqdm_bars
    executor = LocalExecutor(plan, out / "work", bars, dict(results.trainings), jobs)
    results.evaluations = [e for e in results.evaluations if e.stage != stage]
    t0 = time.perf_counter()
    executor.evaluate_stage(results, stage)
    results.stage_seconds[stage] = time.perf_counter() - t0
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    results.notes.append(
        f"the {stage} stage was driven again at {when} (`drivelab reproduce --out {out} "
        f"--redo {stage}`, {results.stage_seconds[stage]:.0f} s); its numbers are from then"
    )
