"""Run a plan in this process, through `workers.pipeline`: demos -> GP fit -> trainings ->
evaluations -> generalization. Everything lands in `<work>/` (expert, runs/<id>/).

One failed training or evaluation does not stop the study: its error is recorded and the
report shows it beside the claims that needed it.
"""

from __future__ import annotations

import inspect
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from workers.errors import UserError
from workers.reproduce.plan import EvalSpec, Plan, TrainingSpec, train_config_dict
from workers.reproduce.progress import StageBars
from workers.reproduce.results import (
    EvalOutcome,
    StudyResults,
    TrainingOutcome,
    band_from_checkpoint_band,
    drive_fields,
    gp_band,
    thin_trace,
)
from workers.reproduce.resume import finished_drives, finished_training

TRAINING_TRACK = "paper"  # the paper's 4.7 km road with its 17 barricades
TRAINING_LAYOUT = "paper17"
DEMOS_FILE = "demos.csv"  # the expert's recorded rounds (a resumed study reads them back)


def _error(exc: BaseException) -> str:
    if isinstance(exc, UserError):
        return str(exc)
    return "".join(traceback.format_exception_only(type(exc), exc)).strip()


class LocalExecutor:
    """The stages of a study, each a method; `run_study` (workers.reproduce.runner) calls
    them in order with a progress bar each.

    `given`: trainings made elsewhere (`--trained`, workers/reproduce/trained.py), used
    instead of training them. `jobs`: evaluations driven side by side in that many worker
    processes (each drive is one core's work; the trainings stay one at a time, since each
    already keeps a core busy and two would only share it).
    """

    name = "local"

    def __init__(
        self,
        plan: Plan,
        work_dir: Path,
        bars: StageBars,
        given: dict[str, TrainingOutcome] | None = None,
        jobs: int = 1,
        resuming: bool = False,
    ) -> None:
        if jobs < 1:
            raise UserError(f"--jobs {jobs}: give 1 or more worker processes")
        self.plan, self.work, self.bars = plan, Path(work_dir), bars
        self.given = dict(given or {})
        self.jobs = jobs
        # Going on with a stopped study (workers/reproduce/resume.py): its finished units
        # are in the results that run_study is given, an unfinished training in its folder.
        self.resuming = resuming
        self.checkpoint: Callable[[], None] = lambda: None  # run_study sets it
        self.drives: list[Any] = []
        self.expert: Any = None

    # -- demos and the expert's GP ---------------------------------------------------
    def demos(self, results: StudyResults) -> None:
        from workers.human.csvio import read_drives, write_drives
        from workers.human.expert import select_expert
        from workers.human.profiles import DEFAULT_PROFILES
        from workers.human.synth import synthesize

        p = self.plan.profile
        demos_file = self.work / DEMOS_FILE
        if self.resuming and results.expert_rounds and demos_file.is_file():
            self.drives = read_drives(demos_file)  # the expert's recorded rounds, as driven
            return
        bar = self.bars("demos", 100, "%")

        def progress(frac: float, msg: str = "") -> None:
            bar.update(round(100 * frac) - bar.n)  # type: ignore[attr-defined]
            bar.set_postfix_str(msg, refresh=False)

        try:
            drives = synthesize(
                DEFAULT_PROFILES[: p.demo_participants],
                TRAINING_TRACK,
                TRAINING_LAYOUT,
                None,
                p.demo_practice_rounds,
                p.demo_rounds,
                p.expert_seed,
                progress,
            )
        finally:
            bar.close()
        choice = select_expert(drives)
        self.drives = [d for d in drives if d.driver == choice.driver and not d.practice]
        write_drives(self.drives, demos_file)
        results.expert_rounds = len(self.drives)
        results.notes.append(
            f"expert: {choice.driver} of {p.demo_participants} synthetic participants, "
            f"{len(self.drives)} recorded rounds (synthetic data)"
        )

    def fit(self, results: StudyResults) -> None:
        from workers.pipeline.expert import (
            build_expert,
            human_band,
            is_cached,
            load_expert,
            save_expert,
        )
        from workers.rl.rsi import DEFAULT_SPEED_RANGE_KMH

        if self.resuming and results.human_band is not None and is_cached(self.work):
            self.expert = load_expert(self.work / "expert", DEFAULT_SPEED_RANGE_KMH)
            return
        bar = self.bars("gp-fit", 1, "fit")
        try:
            self.expert = build_expert(
                self.drives, TRAINING_TRACK, seed=self.plan.profile.expert_seed
            )
            save_expert(self.expert, self.work / "expert")
            bar.update(1)
        finally:
            bar.close()
        results.human_band = band_from_checkpoint_band(human_band(self.expert))

    # -- trainings ---------------------------------------------------------------------
    def train_all(self, results: StudyResults) -> None:
        specs = [t for t in self.plan.runnable_trainings() if t.id not in self.given]
        for tid, outcome in self.given.items():
            results.trainings[tid] = outcome
        if self.given:
            results.notes.append(
                f"{len(self.given)} of {len(self.plan.runnable_trainings())} trainings given "
                "(--trained), not trained by this run: "
                + "; ".join(f"{k}: {v.source}" for k, v in sorted(self.given.items()))
            )
        bar = self.bars("train", len(specs) * self.plan.profile.total_steps, "step")
        try:
            for spec in specs:
                if self.resuming and finished_training(results, spec.id) is not None:
                    bar.update(self.plan.profile.total_steps)
                    continue
                results.trainings[spec.id] = self.train_one(spec, bar)
                self.checkpoint()
        finally:
            bar.close()

    def train_one(self, spec: TrainingSpec, bar: Any) -> TrainingOutcome:
        from workers.pipeline.training import train
        from workers.rl.callbacks import FunctionCallback
        from workers.rl.checkpoint import load_checkpoint
        from workers.rl.config import TrainConfig
        from workers.rl.train import LAST_CHECKPOINT

        t0 = time.perf_counter()
        run_dir = self.work / "runs" / spec.id
        # A stopped study's unfinished training goes on from its last checkpoint, exactly.
        resume = run_dir / LAST_CHECKPOINT if self.resuming else None
        trained_before_s, done = 0.0, [0]
        if resume is not None and resume.is_file():
            state = load_checkpoint(resume)
            trained_before_s, done[0] = float(state["elapsed_s"]), int(state["global_step"])
            bar.update(done[0])
        else:
            resume = None

        def on_update(trainer: Any, row: dict[str, Any]) -> None:
            bar.update(trainer.global_step - done[0])
            done[0] = trainer.global_step
            bar.set_postfix_str(f"{spec.id} sps {row.get('charts/SPS', 0):.0f}", refresh=False)

        try:
            config = TrainConfig.from_dict(train_config_dict(self.plan, spec))
            summary = train(
                config,
                run_dir,
                expert=self.expert,
                # the stage's time so far is stored with each of the trainer's checkpoints
                callbacks=[FunctionCallback(on_update=on_update,
                                            on_checkpoint=lambda *_: self.checkpoint())],
                resume=resume,
                meta={"command": "drivelab reproduce", "study_training": spec.id},
            )  # fmt: skip
        except Exception as exc:
            bar.update(self.plan.profile.total_steps - done[0])
            return TrainingOutcome(
                spec.id, None, done[0], time.perf_counter() - t0, error=_error(exc)
            )
        bar.update(max(0, self.plan.profile.total_steps - done[0]))
        return TrainingOutcome(
            spec.id,
            str(summary["checkpoint"]),
            int(summary["global_step"]),
            trained_before_s + time.perf_counter() - t0,
        )

    # -- evaluations -------------------------------------------------------------------
    def evaluate_stage(self, results: StudyResults, stage: str) -> None:
        specs = self.plan.runnable_evaluations(stage)
        done = finished_drives(results, {s.id for s in specs}) if self.resuming else set()
        todo = [s for s in specs if s.id not in done]
        again = {s.id for s in todo}  # a stopped study's failed drives are driven again
        results.evaluations = [e for e in results.evaluations if e.id not in again]
        bar = self.bars(stage, len(specs), "drive")
        bar.update(len(done))

        def finished(outcome: EvalOutcome) -> None:
            results.evaluations.append(outcome)
            bar.set_postfix_str(outcome.id, refresh=False)
            bar.update(1)
            self.checkpoint()

        try:
            if self.jobs > 1 and len(todo) > 1:
                self._evaluate_side_by_side(todo, results, finished)
            else:
                for spec in todo:
                    finished(self.evaluate_one(spec, results))
        finally:
            bar.close()
            order = {e.id: k for k, e in enumerate(self.plan.evaluations)}
            results.evaluations.sort(key=lambda e: order.get(e.id, len(order)))

    def _evaluate_side_by_side(
        self,
        specs: list[EvalSpec],
        results: StudyResults,
        finished: Callable[[EvalOutcome], None],
    ) -> None:
        """`evaluate_one` in `jobs` spawned processes; `finished` gets each outcome as it
        comes (evaluate_stage puts them in the plan's order).

        Spawned, not forked: the parent has run BLAS (the GP fit) and may run torch, and
        neither promises to survive a fork. Each worker gets the executor's state once."""
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        state = (self.plan, self.work, self.drives, self.expert)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            min(self.jobs, len(specs)), mp_context=ctx, initializer=_init_worker, initargs=state
        ) as pool:
            futures = {pool.submit(_evaluate_in_worker, s, results.trainings): s for s in specs}
            for fut in as_completed(futures):
                try:
                    outcome = fut.result()
                except Exception as exc:  # a worker died: recorded, the study goes on
                    outcome = EvalOutcome.failed(futures[fut], _error(exc))
                finished(outcome)

    def evaluate_one(self, spec: EvalSpec, results: StudyResults) -> EvalOutcome:
        from workers.pipeline.evaluation import evaluate_checkpoint

        t0 = time.perf_counter()
        base = drive_fields(spec)
        trained = results.trainings.get(spec.training)
        if trained is None or trained.checkpoint is None:
            return EvalOutcome.failed(spec, f"training {spec.training} did not finish")
        kwargs: dict[str, Any] = {
            "track": spec.track,
            "layout": spec.layout,
            "layout_seed": spec.layout_seed,
        }
        accepted = inspect.signature(evaluate_checkpoint).parameters
        if spec.random_starts and "random_starts" in accepted:
            kwargs["random_starts"] = True
        if spec.stage == "generalize" and "human_band" in accepted:
            kwargs["human_band"] = self.plan.profile.gen_human_band
        # The scorecard drives the other mode itself: ask for it once per agent.
        kwargs["scorecard"] = (
            self.plan.profile.scorecard
            and spec.stage == "evaluate"
            and spec.mode == "deterministic"
        )
        try:
            ev = evaluate_checkpoint(trained.checkpoint, spec.rounds, spec.mode, 0, **kwargs)
            measured = self.measure(ev.result, spec.stage)
        except Exception as exc:  # recorded; the study goes on
            return EvalOutcome.failed(spec, _error(exc), time.perf_counter() - t0)
        return EvalOutcome(**base, seconds=time.perf_counter() - t0, **measured)

    def measure(self, r: Any, stage: str) -> dict[str, Any]:
        """An EvalResult as EvalOutcome fields: summary (+ variance ratios), thinned trace,
        the human band driven against, the agent's GP band, the barricades."""
        from workers.rl.evaluate import round_ids

        summary = dict(r.summary())
        barricades = summary.pop("barricades", None) or getattr(r, "barricades", None) or []
        ids = round_ids(r.trace, r.attempt) if r.steps else np.zeros(0, dtype=int)
        if stage == "evaluate":
            for k, v in self.variance_ratios(r.trace, ids).items():
                summary.setdefault(k, v)  # the scorecard's own, when it ran
        trace = None
        if r.steps:
            trace = thin_trace(r.trace["station_in_lap"], r.trace["D"], r.trace["V"], ids)
        # A new road's band without the human there (human_band=False) holds no arrays.
        band = band_from_checkpoint_band(r.band) if r.band and "D_mean" in r.band else None
        return {
            "summary": summary,
            "trace": trace,
            "band": band,
            "agent_band": gp_band(r.agent_gp) if r.agent_gp is not None else None,
            "barricades": list(barricades),
        }

    def variance_ratios(self, trace: dict[str, np.ndarray], ids: np.ndarray) -> dict[str, Any]:
        """Lap-to-lap variance agent / expert along s (median, share of s in 0.5-2): the
        paper's claim that the stochastic agent recovers the expert's variability."""
        from workers.gp.measures import variance_ratio

        if np.unique(ids).size < 2 or not self.drives:
            return {}
        length = float(self.expert.reference.track_length_m)
        ex_s = np.concatenate([d.samples["s_m"] for d in self.drives])
        ex_r = np.concatenate(
            [np.full(len(d.samples["s_m"]), k) for k, d in enumerate(self.drives)]
        )
        out: dict[str, Any] = {}
        for key, col in (("D", "D_m"), ("V", "V_kmh")):
            ex_y = np.concatenate([d.samples[col] for d in self.drives])
            vr = variance_ratio(
                (trace["station_in_lap"], trace[key], ids), (ex_s, ex_y, ex_r), length
            )
            out[f"{key}_var_ratio_median"] = vr.median
            out[f"{key}_var_ratio_in_range"] = vr.fraction_in_range
        return out


_WORKER: LocalExecutor | None = None  # the executor of a side-by-side evaluation worker


def _init_worker(plan: Plan, work: Path, drives: list[Any], expert: Any) -> None:
    import torch

    from workers.reproduce.progress import silent

    torch.set_num_threads(1)  # one drive per core: the workers share the cores, not a drive
    global _WORKER
    _WORKER = LocalExecutor(plan, work, silent)
    _WORKER.drives, _WORKER.expert = drives, expert


def _evaluate_in_worker(spec: EvalSpec, trainings: dict[str, TrainingOutcome]) -> EvalOutcome:
    assert _WORKER is not None, "the pool's initializer did not run"
    results = StudyResults({}, {}, "local")
    results.trainings = trainings
    return _WORKER.evaluate_one(spec, results)
