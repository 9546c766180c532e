"""Run a plan through a running `drivelab serve`: every stage is a job of the service's
queue (demos, gp-fit, one run per training, evaluations), so the dashboard shows the study
live; this process only queues, waits and reads the answers back.

The REST API is the one of README "Service" (Bearer admin token). Finding the service:
`--api URL` / `DRIVELAB_API_URL`, else http://127.0.0.1:8000 if its /api/health answers;
the token: `--token` / `DRIVELAB_ADMIN_TOKEN`, else `$DRIVELAB_HOME/admin_token`.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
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
    drive_fields,
    thin_trace,
)

DEFAULT_API_URL = "http://127.0.0.1:8000"
PROBE_TIMEOUT_S = 0.5  # a service on this machine answers its health check at once
REQUEST_TIMEOUT_S = 60.0
POLL_S = 2.0
DONE = ("succeeded", "failed", "cancelled")
# RunConfig fields (workers/jobs/params.py); every other TrainConfig field is an override.
RUN_FIELDS = ("track", "layout", "layout_seed", "total_steps", "num_envs", "policy")


@dataclass(frozen=True)
class Target:
    url: str
    token: str


def _token_file() -> Path:
    from workers.reproduce.publish import data_home

    return data_home() / "admin_token"  # where `drivelab serve` makes it (backend/auth.py)


def _healthy(url: str) -> bool:
    try:
        with urllib.request.urlopen(f"{url}/api/health", timeout=PROBE_TIMEOUT_S) as r:
            return r.status == 200
    except (OSError, ValueError):
        return False


def discover(api: str | None, token: str | None) -> Target | None:
    """The service to use, or None (run locally). A service named but not answering, or
    one without a token, is the user's mistake."""
    named = api or os.environ.get("DRIVELAB_API_URL")
    url = (named or DEFAULT_API_URL).rstrip("/")
    if not _healthy(url):
        if named:
            raise UserError(
                f"no drivelab service answers at {url}/api/health; start "
                "`drivelab serve` or run with --local"
            )
        return None
    tok = token or os.environ.get("DRIVELAB_ADMIN_TOKEN")
    if not tok and _token_file().is_file():
        tok = _token_file().read_text().strip()
    if not tok:
        if named:
            raise UserError(
                f"the service at {url} needs the admin token: pass --token or set "
                "DRIVELAB_ADMIN_TOKEN"
            )
        return None
    return Target(url, tok)


class Client:
    def __init__(self, target: Target) -> None:
        self.t = target

    def call(self, method: str, path: str, body: Any = None) -> Any:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(
            f"{self.t.url}{path}",
            data=data,
            method=method,
            headers={"Authorization": f"Bearer {self.t.token}", "Content-Type": "application/json"},
        )
        try:
            with urllib.request.urlopen(req, timeout=REQUEST_TIMEOUT_S) as r:
                return json.loads(r.read() or b"null")
        except urllib.error.HTTPError as exc:
            detail = exc.read().decode(errors="replace")[:500]
            if exc.code in (401, 403):
                raise UserError(
                    f"the service refused the token ({exc.code}): pass the admin token with --token"
                ) from None
            raise UserError(f"{method} {path}: HTTP {exc.code}: {detail}") from None
        except urllib.error.URLError as exc:
            raise UserError(
                f"{method} {path}: the service at {self.t.url} is gone ({exc.reason})"
            ) from None


def run_payload(plan: Plan, spec: TrainingSpec, gp_fit_id: int | None) -> dict[str, Any]:
    """POST /api/experiments/{id}/runs body of a training."""
    cfg = train_config_dict(plan, spec)
    seed = int(cfg.pop("seed"))
    reward = dict(cfg.pop("reward", {}))
    config: dict[str, Any] = {k: cfg.pop(k) for k in RUN_FIELDS if k in cfg}
    config["reward_mode"] = reward.pop("mode", "stochastic")
    if reward:
        cfg["reward"] = reward
    config["overrides"] = cfg
    body: dict[str, Any] = {"name": spec.id, "seed": seed, "config": config}
    if gp_fit_id is not None:
        body["gp_fit_id"] = gp_fit_id
    return body


class ServiceExecutor:
    def __init__(self, plan: Plan, target: Target, bars: StageBars, work_dir: Path) -> None:
        self.plan, self.api, self.bars, self.work = plan, Client(target), bars, work_dir
        self.name = f"service {target.url}"
        self.demos_job: int | None = None
        self.fit_id: int | None = None
        self.expert_rounds: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.runs: dict[str, int] = {}
        self.length_m = 0.0

    # -- waiting -----------------------------------------------------------------------
    def wait(self, job_ids: list[int], bar: Any, scale: float = 1.0) -> dict[int, dict[str, Any]]:
        """Poll the jobs until each ended; the bar shows the sum of their progress."""
        final: dict[int, dict[str, Any]] = {}
        shown = 0.0
        while len(final) < len(job_ids):
            total = 0.0
            for jid in job_ids:
                job = final.get(jid) or self.api.call("GET", f"/api/jobs/{jid}")
                if job["status"] in DONE:
                    final[jid] = job
                    total += 1.0
                else:
                    total += float(job.get("progress") or 0.0)
                    bar.set_postfix_str(f"job {jid}: {job.get('message', '')}"[:60], refresh=False)
            bar.update(total * scale - shown)
            shown = total * scale
            if len(final) < len(job_ids):
                time.sleep(POLL_S)
        return final

    # -- stages ------------------------------------------------------------------------
    def demos(self, results: StudyResults) -> None:
        p = self.plan.profile
        job = self.api.call(
            "POST",
            "/api/jobs",
            {
                "kind": "demos",
                "params": {
                    "participants": p.demo_participants,
                    "rounds": p.demo_rounds,
                    "practice_rounds": p.demo_practice_rounds,
                    "seed": p.expert_seed,
                },
            },
        )
        bar = self.bars("demos", 1, "job")
        try:
            done = self.wait([job["id"]], bar)[job["id"]]
        finally:
            bar.close()
        if done["status"] != "succeeded":
            raise UserError(f"the demos job {job['id']} {done['status']}: {done.get('error')}")
        self.demos_job = job["id"]
        results.notes.append(f"service demos job {job['id']} (synthetic participants)")

    def fit(self, results: StudyResults) -> None:
        job = self.api.call(
            "POST", "/api/jobs", {"kind": "gp-fit", "params": {}, "after_job_id": self.demos_job}
        )
        bar = self.bars("gp-fit", 1, "job")
        try:
            done = self.wait([job["id"]], bar)[job["id"]]
        finally:
            bar.close()
        if done["status"] != "succeeded":
            raise UserError(f"the gp-fit job {job['id']} {done['status']}: {done.get('error')}")
        self.fit_id = int(done["result"]["gp_fit_id"])
        fit = self.api.call("GET", f"/api/gp-fits/{self.fit_id}")
        self.length_m = float(fit.get("track_length_m") or 0.0)
        results.human_band = self.band(self.fit_id)
        for did in fit.get("drive_ids") or []:
            cols = self.api.call("GET", f"/api/drives/{did}/samples?every=1")["columns"]
            s = (
                np.mod(np.asarray(cols["s_m"]), self.length_m)
                if self.length_m
                else np.asarray(cols["s_m"])
            )
            self.expert_rounds.append((s, np.asarray(cols["D_m"]), np.asarray(cols["V_kmh"])))
        results.expert_rounds = len(self.expert_rounds)

    def band(self, fit_id: int) -> dict[str, np.ndarray]:
        b = self.api.call("GET", f"/api/gp-fits/{fit_id}/bands?points=2000")
        z = float(b["z"]) or 1.0
        out = {"s_m": np.asarray(b["s_m"])}
        for key in ("D", "V"):
            mean, upper = np.asarray(b[key]["mean"]), np.asarray(b[key]["upper"])
            out[f"{key}_mean"], out[f"{key}_std"] = mean, (upper - mean) / z
        return out

    def train_all(self, results: StudyResults) -> None:
        p = self.plan.profile
        exp = self.api.call(
            "POST",
            "/api/experiments",
            {
                "name": f"reproduce-{p.name}-{time.strftime('%Y%m%d-%H%M%S')}",
                "description": f"drivelab reproduce --profile {p.name}: {p.description}",
            },
        )
        jobs: dict[str, int] = {}
        for spec in self.plan.runnable_trainings():
            made = self.api.call(
                "POST",
                f"/api/experiments/{exp['id']}/runs",
                run_payload(self.plan, spec, self.fit_id),
            )
            self.runs[spec.id] = int(made["run"]["id"])
            jobs[spec.id] = int(made["job"]["id"])
        results.notes.append(f"service experiment {exp['id']} ({exp['name']})")
        bar = self.bars("train", len(jobs) * p.total_steps, "step")
        t0 = time.perf_counter()
        try:
            final = self.wait(list(jobs.values()), bar, scale=p.total_steps)
        finally:
            bar.close()
        for tid, jid in jobs.items():
            job = final[jid]
            ok = job["status"] == "succeeded"
            results.trainings[tid] = TrainingOutcome(
                tid,
                f"run:{self.runs[tid]}" if ok else None,
                int((job.get("result") or {}).get("global_step") or 0),
                time.perf_counter() - t0,
                run_id=self.runs[tid],
                error=None if ok else f"job {jid} {job['status']}: {job.get('error')}",
            )

    def evaluate_stage(self, results: StudyResults, stage: str) -> None:
        specs = self.plan.runnable_evaluations(stage)
        queued: list[tuple[Any, dict[str, Any]]] = []
        for spec in specs:
            t = results.trainings.get(spec.training)
            if t is None or t.run_id is None or t.error:
                results.evaluations.append(
                    EvalOutcome.failed(spec, f"training {spec.training} did not finish")
                )
                continue
            body = {"rounds": spec.rounds, "mode": spec.mode, "seed": 0}
            for k in ("track", "layout", "layout_seed"):
                if getattr(spec, k) is not None:
                    body[k] = getattr(spec, k)
            if spec.stage == "generalize" and not self.plan.profile.gen_human_band:
                body["human_band"] = False  # barricades only: no expert drives the new road
            if spec.random_starts:
                body["random_starts"] = True
            try:
                ev = self.api.call("POST", f"/api/runs/{t.run_id}/evaluations", body)
            except UserError as exc:  # e.g. a track the service's evaluation cannot drive yet
                results.evaluations.append(EvalOutcome.failed(spec, str(exc)))
                continue
            queued.append((spec, ev))
        bar = self.bars(stage, len(queued), "drive")
        t0 = time.perf_counter()
        try:
            final = self.wait([int(ev["job_id"]) for _, ev in queued], bar)
        finally:
            bar.close()
        per = (time.perf_counter() - t0) / max(len(queued), 1)
        for spec, ev in queued:
            job = final[int(ev["job_id"])]
            if job["status"] != "succeeded":
                error = f"job {job['id']} {job['status']}: {job.get('error')}"
                results.evaluations.append(EvalOutcome.failed(spec, error, per))
                continue
            results.evaluations.append(self.read_evaluation(spec, int(ev["id"]), per, stage))

    def read_evaluation(
        self, spec: EvalSpec, ev_id: int, seconds: float, stage: str
    ) -> EvalOutcome:
        ev = self.api.call("GET", f"/api/evaluations/{ev_id}")
        summary = dict((ev.get("similarity") or {}).get("band") or {})
        run_id = self.runs.get(spec.training)
        drives = (
            self.api.call("GET", f"/api/drives?run_id={run_id}&limit=500")["items"]
            if run_id
            else []
        )
        s_all, d_all, v_all, r_all = [], [], [], []
        for k, d in enumerate(x for x in drives if x.get("evaluation_id") == ev_id):
            cols = self.api.call("GET", f"/api/drives/{d['id']}/samples?every=1")["columns"]
            s = np.asarray(cols["s_m"])
            s_all.append(np.mod(s, self.length_m) if self.length_m and spec.track is None else s)
            d_all.append(np.asarray(cols["D_m"]))
            v_all.append(np.asarray(cols["V_kmh"]))
            r_all.append(np.full(len(s), k))
        trace = None
        if s_all:
            s, dd, vv, rr = (np.concatenate(x) for x in (s_all, d_all, v_all, r_all))
            trace = thin_trace(s, dd, vv, rr)
            if stage == "evaluate" and len(s_all) >= 2 and len(self.expert_rounds) >= 2:
                summary.update(
                    {k: v for k, v in self._ratios(s, dd, vv, rr).items() if k not in summary}
                )
        agent_fit = ev.get("agent_gp_fit_id")
        return EvalOutcome(
            **drive_fields(spec),
            summary=summary,
            seconds=seconds,
            trace=trace,
            band=None,  # own road: the study's human band; a new road's is not served yet
            agent_band=self.band(int(agent_fit)) if agent_fit else None,
            barricades=list(summary.pop("barricades", None) or []),
        )

    def _ratios(self, s: np.ndarray, d: np.ndarray, v: np.ndarray, r: np.ndarray) -> dict[str, Any]:
        from workers.gp.measures import variance_ratio

        ex_s = np.concatenate([x[0] for x in self.expert_rounds])
        ex_r = np.concatenate([np.full(len(x[0]), k) for k, x in enumerate(self.expert_rounds)])
        out: dict[str, Any] = {}
        for key, col, ya in (("D", 1, d), ("V", 2, v)):
            ex_y = np.concatenate([x[col] for x in self.expert_rounds])
            vr = variance_ratio((s, ya, r), (ex_s, ex_y, ex_r), self.length_m)
            out[f"{key}_var_ratio_median"] = vr.median
            out[f"{key}_var_ratio_in_range"] = vr.fraction_in_range
        return out
