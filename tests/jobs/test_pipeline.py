"""The shipped job kinds on the real libraries: demos -> gp-fit -> train -> evaluate.

Small sizes (2 participants x 2 rounds, a few PPO updates) keep this under a minute or two
on 2 cores; the whole chain is queued at once and ordered by job dependencies.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import select

from backend.crud import create_experiment, create_job, create_run
from backend.schemas import RunIn
from db import Database, open_database, queue
from db.models import Checkpoint, Drive, Driver, Evaluation, GPFit, Job, MetricPoint, Run
from tests.runner.helpers import wait_for
from workers.jobs.train import KEEP_CHECKPOINTS
from workers.runner.local import WorkerSettings, worker_loop

FAST = WorkerSettings(exit_when_idle=True, poll_s=0.05, tick_s=0.05, heartbeat_s=0.3)
# A fixed batch: the step numbers of the updates then do not depend on how episodes go.
TRAIN = {
    "total_steps": 3072,
    "num_envs": 4,
    "checkpoint_every_updates": 2,
    "overrides": {"dynamic_batch": False},
}


@pytest.fixture(scope="module")
def seeded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Database, int]]:
    """A database with a synthetic expert and its GP fit (shared: they take a while)."""
    home = tmp_path_factory.mktemp("jobs")
    database = open_database(f"sqlite:///{home / 'drivelab.db'}")
    with database.write() as s:
        a = create_job(s, "demos", {"participants": 2, "rounds": 2, "practice_rounds": 0})
        create_job(s, "gp-fit", {}, after_job_id=a.id)
        exp_id = create_experiment(s, "jobs").id
    worker_loop(database, "seed", threading.Event(), FAST)
    with database.read() as s:
        assert [j.status for j in s.scalars(select(Job).order_by(Job.id))] == [
            "succeeded",
            "succeeded",
        ]
    yield database, exp_id
    database.dispose()


def _queue_run(database: Database, exp_id: int, name: str) -> tuple[int, int]:
    with database.write() as s:
        run, job = create_run(s, exp_id, RunIn(name=name, seed=7, config=TRAIN))
        return run.id, job.id


def _metrics(database: Database, run_id: int) -> dict[tuple[int, str], float]:
    with database.read() as s:
        rows = s.execute(
            select(MetricPoint.step, MetricPoint.name, MetricPoint.value).where(
                MetricPoint.run_id == run_id
            )
        ).all()
    return {(step, name): value for step, name, value in rows}


def test_demos_and_gp_fit_store_real_results(seeded: tuple[Database, int]) -> None:
    database, _ = seeded
    with database.read() as s:
        drives = s.scalars(select(Drive)).all()
        assert len(drives) == 4 and {d.source for d in drives} == {"synthetic"}
        assert all(d.n_samples > 1000 for d in drives)  # a full lap at 10 Hz
        experts = s.scalars(select(Driver).where(Driver.expert.is_(True))).all()
        assert len(experts) == 1
        fit = s.scalars(select(GPFit)).one()
        assert fit.driver_id == experts[0].id and len(fit.drive_ids) == 2
        assert fit.track_length_m > 4000


def test_train_and_evaluate(seeded: tuple[Database, int]) -> None:
    database, exp_id = seeded
    run_id, job_id = _queue_run(database, exp_id, "plain")
    with database.write() as s:
        create_job(s, "evaluate", {"run_id": run_id, "rounds": 1}, after_job_id=job_id)
    worker_loop(database, "w", threading.Event(), FAST)
    with database.read() as s:
        statuses = {j.kind: (j.status, j.error) for j in s.scalars(select(Job))}
        assert statuses["train"] == ("succeeded", ""), statuses
        assert statuses["evaluate"] == ("succeeded", ""), statuses
        run = s.get(Run, run_id)
        assert run is not None and run.status == "succeeded" and run.last_step == 3072
        cks = s.scalars(select(Checkpoint).where(Checkpoint.run_id == run_id)).all()
        assert cks and max(c.step for c in cks) == 3072
        # the newest KEEP_CHECKPOINTS, stored relative to the artifact folder
        assert len(cks) == KEEP_CHECKPOINTS
        for ck in cks:
            assert not Path(ck.path).is_absolute() and not ck.path.startswith("..")
            data = (database.artifact_dir / ck.path).read_bytes()
            assert len(data) == ck.size_bytes and hashlib.sha256(data).hexdigest() == ck.sha256
        ev = s.scalars(select(Evaluation).where(Evaluation.run_id == run_id)).one()
        assert ev.rounds == 1 and "band" in ev.similarity
        agent = s.scalars(select(Drive).where(Drive.evaluation_id == ev.id)).all()
        assert agent and {d.source for d in agent} == {"agent"}
    steps = sorted({step for step, _ in _metrics(database, run_id)})
    assert steps == [512 * k for k in range(1, 7)]


def test_an_intent_run_trains_and_evaluates_through_the_jobs(
    seeded: tuple[Database, int],
) -> None:
    """A policy told its path (intent features) goes through the service as any other: the
    evaluation job tells it paths of the expert GP that its checkpoint carries."""
    from workers.rewards.intent import INTENT_SIZE
    from workers.rl.checkpoint import load_policy
    from workers.rl.inputs import input_size

    database, exp_id = seeded
    overrides = {"dynamic_batch": False, "intent_features": True,
                 "reward": {"path_per_lap": True}}  # fmt: skip
    config_in = {**TRAIN, "overrides": overrides}
    with database.write() as s:
        run, job = create_run(s, exp_id, RunIn(name="intent", seed=7, config=config_in))
        run_id = run.id
        create_job(s, "evaluate", {"run_id": run_id, "rounds": 1}, after_job_id=job.id)
    worker_loop(database, "w", threading.Event(), FAST)
    with database.read() as s:
        jobs = s.scalars(select(Job).where(Job.kind.in_(["train", "evaluate"]))).all()
        statuses = {j.kind: (j.status, j.error) for j in jobs if j.params["run_id"] == run_id}
        assert statuses == {"train": ("succeeded", ""), "evaluate": ("succeeded", "")}
        ck = s.scalars(select(Checkpoint).where(Checkpoint.run_id == run_id)
                       .order_by(Checkpoint.step.desc())).first()  # fmt: skip
        ev = s.scalars(select(Evaluation).where(Evaluation.run_id == run_id)).one()
        assert ev.rounds == 1 and "band" in ev.similarity
        assert s.scalars(select(Drive).where(Drive.evaluation_id == ev.id)).all()
    assert ck is not None
    _, config, _ = load_policy(database.artifact_dir / ck.path)
    assert config.intent_features and config.reward.path_per_lap
    assert input_size(config) == input_size(None) + INTENT_SIZE


def _train_in_child(url: str) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    worker_loop(open_database(url, migrate=False), "victim", threading.Event(), FAST)


@pytest.mark.slow  # 15-45 s: the default run stays under 15 minutes on 2 cores
def test_training_killed_mid_run_resumes_without_losing_or_repeating_metrics(
    seeded: tuple[Database, int],
) -> None:
    database, exp_id = seeded
    ref_id, _ = _queue_run(database, exp_id, "reference")
    worker_loop(database, "ref", threading.Event(), FAST)
    reference = _metrics(database, ref_id)

    run_id, job_id = _queue_run(database, exp_id, "killed")
    proc = mp.get_context("spawn").Process(target=_train_in_child, args=(str(database.url),))
    proc.start()

    def past_checkpoint() -> bool:
        # At least one checkpoint and one update after it: the kill loses work in flight.
        with database.read() as s:
            ck = s.scalar(select(Checkpoint.step).where(Checkpoint.run_id == run_id))
            steps = s.scalars(select(MetricPoint.step).where(MetricPoint.run_id == run_id))
            return ck is not None and max(steps, default=0) > ck

    try:
        wait_for(past_checkpoint, timeout=180, every=0.02)
    finally:
        assert proc.pid is not None
        os.kill(proc.pid, signal.SIGKILL)
        proc.join(10)
    with database.read() as s:
        job = s.get(Job, job_id)
        assert job is not None and job.status == "running"
    wait_for(lambda: queue.requeue_stale(database, 1.0)["requeued"] == [job_id], timeout=30)
    worker_loop(database, "rescuer", threading.Event(), FAST)
    with database.read() as s:
        job = s.get(Job, job_id)
        assert job is not None and job.status == "succeeded" and job.attempts == 2, job.error
        assert "resuming from" in job.log_tail
    resumed = _metrics(database, run_id)
    assert set(resumed) == set(reference)  # same (step, name) pairs: none lost, none extra
    # Values are not compared: the simulator is chaotic, and two processes whose BLAS
    # kernels round differently in the last digit drift apart within a few updates. The
    # learner's own tests cover bit-exact resume within one process.


def test_results_through_the_api(seeded: tuple[Database, int]) -> None:
    from fastapi.testclient import TestClient

    from backend.app import create_app
    from backend.settings import Settings

    database, _ = seeded
    token = "jobs-test-token-0123456789"
    app = create_app(Settings(db_url=str(database.url), admin_token=token))
    with TestClient(app, headers={"Authorization": f"Bearer {token}"}) as c:
        runs = c.get("/api/runs", params={"status": "succeeded", "sort": "id"}).json()["items"]
        assert runs
        run = runs[0]
        cks = c.get(f"/api/runs/{run['id']}/checkpoints").json()
        r = c.get(f"/api/checkpoints/{cks[-1]['id']}/download")
        assert r.status_code == 200
        assert hashlib.sha256(r.content).hexdigest() == cks[-1]["sha256"]
        assert r.headers["x-checksum-sha256"] == cks[-1]["sha256"]
        m = c.get(f"/api/runs/{run['id']}/metrics", params={"names": "losses/value"}).json()
        assert m["series"]["losses/value"]["step"][-1] == run["last_step"]
        full = c.get(f"/api/runs/{run['id']}/metrics")
        again = c.get(
            f"/api/runs/{run['id']}/metrics", headers={"If-None-Match": full.headers["etag"]}
        )
        assert again.status_code == 304
        evals = c.get("/api/evaluations", params={"run_id": run["id"]}).json()["items"]
        assert evals and evals[0]["rounds"] == 1
        queued = c.post(f"/api/runs/{run['id']}/evaluations", json={"rounds": 2})
        assert queued.status_code == 202, queued.text
        job = c.get(f"/api/jobs/{queued.json()['job_id']}").json()
        assert job["kind"] == "evaluate" and job["params"]["run_id"] == run["id"]
        assert c.post("/api/runs/999/evaluations", json={}).status_code == 404
