"""`lookahead_m` of the synthetic participants through the service: the REST request, the
stored job parameters, and the demos job handing it to the expert's sessions."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from workers.human.plan import MIN_LOOKAHEAD_M
from workers.jobs import demos
from workers.jobs.params import DemosParams

SQLITE_ONLY = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)


@SQLITE_ONLY
def test_the_api_stores_lookahead_m_and_defaults_to_the_whole_layout(client: TestClient) -> None:
    r = client.post("/api/jobs", json={"kind": "demos", "params": {"lookahead_m": 150}})
    assert r.status_code == 201, r.text
    job = client.get(f"/api/jobs/{r.json()['id']}").json()
    assert job["params"]["lookahead_m"] == 150.0
    r = client.post("/api/jobs", json={"kind": "demos", "params": {}})
    assert client.get(f"/api/jobs/{r.json()['id']}").json()["params"]["lookahead_m"] is None


@SQLITE_ONLY
@pytest.mark.parametrize("bad", [MIN_LOOKAHEAD_M - 1.0, -5.0, "far", "Infinity"])
def test_a_bad_lookahead_m_is_a_422_naming_the_field(client: TestClient, bad: Any) -> None:
    r = client.post("/api/jobs", json={"kind": "demos", "params": {"lookahead_m": bad}})
    assert r.status_code == 422, r.text
    item = r.json()["detail"][0]
    assert item["loc"] == ["body", "demos", "params", "lookahead_m"]
    if isinstance(bad, float):
        assert f"at least {MIN_LOOKAHEAD_M:.0f} m" in item["msg"]
    assert client.get("/api/jobs").json()["total"] == 0


def test_the_bound_is_the_planners() -> None:
    assert DemosParams(lookahead_m=MIN_LOOKAHEAD_M).lookahead_m == MIN_LOOKAHEAD_M
    with pytest.raises(ValueError, match="lookahead_m"):
        DemosParams(lookahead_m=MIN_LOOKAHEAD_M - 0.1)


class _Stop(Exception):
    pass


class _Ctx:
    def __init__(self) -> None:
        self.logs: list[str] = []

    def log(self, msg: str) -> None:
        self.logs.append(msg)

    def progress(self, frac: float, msg: str) -> None:
        pass

    def check_stop(self) -> None:
        pass


@pytest.mark.parametrize("lookahead_m", [150.0, None])
def test_the_demos_job_hands_lookahead_m_to_the_sessions(
    monkeypatch: pytest.MonkeyPatch, lookahead_m: float | None
) -> None:
    import workers.human.synth as synth

    seen: dict[str, Any] = {}

    def fake_synthesize(profiles: Any, **kwargs: Any) -> None:
        seen.update(kwargs)
        raise _Stop  # the drives themselves are tests/human/test_lookahead.py's

    monkeypatch.setattr(synth, "synthesize", fake_synthesize)
    ctx = _Ctx()
    with pytest.raises(_Stop):
        demos.run(DemosParams(participants=1, lookahead_m=lookahead_m), ctx)
    assert seen["lookahead_m"] == lookahead_m
    assert ("150 m ahead" if lookahead_m else "the whole layout ahead") in ctx.logs[0]
