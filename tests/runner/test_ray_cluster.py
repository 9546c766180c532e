"""Ray with two nodes and PostgreSQL as the shared store: `drivelab worker --ray` drains a
mix of jobs on a head and a second node (both on loopback), then the second node is killed
while a training runs there. The job is requeued and resumes from its checkpoint, read
from the shared artifact folder, on the node left, with every metric point stored once."""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select

from db import Database, open_database, queue
from db.models import Job, MetricPoint
from tests import pg
from tests.db.fixtures import make_run
from tests.runner.helpers import TEST_KINDS, enqueue_work, wait_for

ray = pytest.importorskip("ray")
from ray.cluster_utils import Cluster  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
KINDS = f"{TEST_KINDS},tests.runner.cluster_kinds"


# Start-up options that keep two nodes cheap on a small machine: no dashboard, autoscaler
# monitor or log monitor (nothing here reads them), an object store just above Ray's
# 75 MiB minimum (the jobs pass no objects), one CPU a node. The node health check runs
# every 0.5 s, so a killed node is declared dead within ~1.5 s, not Ray's default ~15 s.
# No Python worker is started ahead for the first driver: the drivelab driver's tasks
# carry a runtime environment (the forwarded variables), so they could not use it anyway.
OBJECT_STORE_BYTES = 80 * 1024 * 1024
HEAD_SYSTEM_CONFIG = {
    "prestart_worker_first_driver": False,
    "health_check_initial_delay_ms": 0,
    "health_check_period_ms": 500,
    "health_check_timeout_ms": 1000,
    "health_check_failure_threshold": 3,
}
NODE_ARGS: dict[str, Any] = {"num_cpus": 1, "object_store_memory": OBJECT_STORE_BYTES}


@pytest.fixture
def two_nodes(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Any, Any, Any]]:
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")  # no report thread, no network
    for attempt in range(3):
        # A raylet must register within Ray's fixed 30 s: on a machine loaded with other
        # work it sometimes does not, so the cluster gets a few tries.
        cluster = Cluster(initialize_head=False, connect=False)
        try:
            cluster.add_node(
                **NODE_ARGS, include_dashboard=False, no_monitor=True,
                include_log_monitor=False, _system_config=HEAD_SYSTEM_CONFIG,
            )  # fmt: skip
            second = cluster.add_node(**NODE_ARGS)
            cluster.wait_for_nodes()
            break
        except Exception:
            cluster.shutdown()
            if attempt == 2:
                raise
    try:
        yield cluster, cluster.head_node, second
    finally:
        if ray.is_initialized():
            ray.shutdown()
        # Not gracefully: the test is over, and a graceful stop waits for every process.
        for node in [*cluster.worker_nodes, cluster.head_node]:
            cluster.remove_node(node, allow_graceful=False)
        cluster.shutdown()


@pytest.fixture
def pg_db(pg_server: pg.PgServer, tmp_path: Path) -> Iterator[tuple[str, Database]]:
    url = pg_server.new_database(pg.TEMPLATE)
    db = open_database(url)
    try:
        yield url, db
    finally:
        db.dispose()
        pg_server.drop_database(url)


def _train(db: Database, out: Path, **params: Any) -> tuple[int, int]:
    run_id = make_run(db, name=f"r{len(params)}-{os.urandom(3).hex()}")
    with db.write() as s:
        job = queue.enqueue(s, "test-train", {"out": str(out), **params}, run_id=run_id)
        return job.id, run_id


def _attempts(out: Path) -> dict[int, list[tuple[str, int]]]:
    got: dict[int, list[tuple[str, int]]] = collections.defaultdict(list)
    for line in out.read_text().splitlines() if out.exists() else []:
        job_id, node, start = line.split()
        got[int(job_id)].append((node, int(start)))
    return got


def _job(db: Database, job_id: int) -> Job:
    with db.read() as s:
        job = s.get(Job, job_id)
        assert job is not None
        return job


def _steps(db: Database, run_id: int) -> list[int]:
    with db.read() as s:
        return list(
            s.scalars(
                select(MetricPoint.step)
                .where(MetricPoint.run_id == run_id, MetricPoint.name == "train/x")
                .order_by(MetricPoint.step)
            )
        )


@pytest.mark.slow  # 15-45 s: the default run stays under 15 minutes on 2 cores
def test_two_nodes_share_the_queue_and_a_lost_node_is_resumed_elsewhere(
    two_nodes: tuple[Any, Any, Any], pg_db: tuple[str, Database], tmp_path: Path
) -> None:
    cluster, head, second = two_nodes
    url, db = pg_db
    home = tmp_path / "shared"  # the artifact folder every node sees (one machine here)
    ran, where = tmp_path / "ran.txt", tmp_path / "where.txt"
    work = enqueue_work(db, 6, out=str(ran), seconds=0.05)
    [failing] = enqueue_work(db, 1, fail=True)
    short = [_train(db, where, steps=6, step_s=0.02, checkpoint_every=2) for _ in range(2)]

    env = {**os.environ, "DRIVELAB_JOB_MODULES": KINDS, "PYTHONPATH": str(REPO),
           "DRIVELAB_DB_URL": url, "DRIVELAB_HOME": str(home)}  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "workers.cli.main", "worker", "--ray", cluster.address, "-n", "2"],
        env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        every = [*work, failing, *(j for j, _ in short)]
        wait_for(lambda: all(_job(db, j).status in ("succeeded", "failed") for j in every), 240)
        counts = collections.Counter(int(line.split()[0]) for line in ran.read_text().split("\n")
                                     if line)  # fmt: skip
        assert sorted(counts) == work and set(counts.values()) == {1}
        assert all(_job(db, j).status == "succeeded" for j in work)
        assert "asked to fail" in _job(db, failing).error
        for job_id, run_id in short:
            assert _job(db, job_id).status == "succeeded"
            assert _steps(db, run_id) == list(range(1, 7))
        nodes = {head.node_id, second.node_id}
        assert {n for a in _attempts(where).values() for n, _ in a} <= nodes

        # A job that holds the head's one CPU is claimed first, so Ray places the training
        # claimed right after it on the second node. (Ray prefers the driver's node, the
        # head, while it has a free CPU; both nodes' worker processes are warm from the mix,
        # so no process starts from here on.)
        [hold] = enqueue_work(db, 1, seconds=2.0)
        job_id, run_id = _train(db, where, steps=30, step_s=0.1, checkpoint_every=5)
        wait_for(lambda: len(_steps(db, run_id)) >= 12, 120)
        [(node, start)] = _attempts(where)[job_id]
        assert (node, start) == (second.node_id, 0)
        # The second node dies with the training on it; the head takes it over once the
        # hold is done.
        cluster.remove_node(second, allow_graceful=False)
        wait_for(lambda: _job(db, job_id).status in ("succeeded", "failed"), 180)
        job = _job(db, job_id)
        assert job.status == "succeeded", job.error
        assert _job(db, hold).status == "succeeded"
        assert job.attempts == 2  # the lost attempt counted, the resumed one finished
        (first_node, _), (then_node, resumed_from) = _attempts(where)[job_id]
        assert (first_node, then_node) == (second.node_id, head.node_id)
        # It resumed from a checkpoint the lost node wrote into the shared folder...
        assert resumed_from >= 10 and resumed_from % 5 == 0
        assert job.result == {"resumed_from": resumed_from}
        assert (home / "artifacts" / "test-train" / f"{job_id}.json").is_file()
        # ...and every step's point is stored exactly once: none lost, none doubled.
        assert _steps(db, run_id) == list(range(1, 31))
        with db.read() as s:
            values = s.scalars(select(MetricPoint.value).where(MetricPoint.run_id == run_id)).all()
        assert sorted(values) == [float(i) for i in range(1, 31)]
    finally:
        # Ctrl-C: Ray's driver takes SIGTERM over (it exits at once with status 15).
        proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
    assert proc.returncode == 0, (proc.returncode, output[-3000:])
    assert "ray worker:" in output
