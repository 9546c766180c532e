"""First start: on an empty database, queue the default synthetic expert, its GP fit, a
short demo training and its evaluation, so that a new user sees a live experiment at once
(how long the chain takes: README, "Service").
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select

from backend.crud import create_experiment, create_job, create_run
from backend.schemas import RunIn
from backend.studies.seed import seed_demo_study
from db.engine import Database
from db.models import Drive, Experiment, Job
from workers.human.profiles import SESSION_PARTICIPANTS, SESSION_PRACTICE_ROUNDS, SESSION_ROUNDS
from workers.jobs.params import RunConfig

DEMO_EXPERIMENT = "demo"


@dataclass
class SeedPlan:
    participants: int = SESSION_PARTICIPANTS
    rounds: int = SESSION_ROUNDS
    practice_rounds: int = SESSION_PRACTICE_ROUNDS
    total_steps: int = 60_000
    eval_rounds: int = 2
    num_envs: int = 4


def seed(db: Database, plan: SeedPlan | None = None) -> dict[str, int] | None:
    """Queue demos -> gp-fit -> train on an empty database (one transaction); else None."""
    plan = plan or SeedPlan()
    with db.write() as s:
        # Checked inside the write transaction: two servers starting at once seed once.
        if any(s.scalar(select(func.count()).select_from(t)) for t in (Job, Drive, Experiment)):
            return None
        demos = create_job(
            s,
            "demos",
            {
                "participants": plan.participants,
                "rounds": plan.rounds,
                "practice_rounds": plan.practice_rounds,
            },
        )
        fit = create_job(s, "gp-fit", {}, after_job_id=demos.id)
        exp = create_experiment(
            s, DEMO_EXPERIMENT, "Seeded on first start: the synthetic expert and a short PPO run."
        )
        run, train = create_run(
            s,
            exp.id,
            RunIn(
                name="demo-ppo",
                seed=1,
                config=RunConfig(total_steps=plan.total_steps, num_envs=plan.num_envs),
            ),
            after_job_id=fit.id,
        )
        ev = create_job(
            s, "evaluate", {"run_id": run.id, "rounds": plan.eval_rounds}, after_job_id=train.id
        )
        # The blind Turing test's demo study: synthetic humans against the shipped agent.
        study = seed_demo_study(s, db.artifact_dir, demos.id) or {}
        return {
            "demos": demos.id,
            "gp_fit": fit.id,
            "train": train.id,
            "evaluate": ev.id,
            "run": run.id,
            **study,
        }
