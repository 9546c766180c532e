"""The stages run in order, timed, whatever the executor."""

from __future__ import annotations

from workers.reproduce.plan import build_plan
from workers.reproduce.profiles import QUICK
from workers.reproduce.runner import STAGES, run_study


class FakeExecutor:
    name = "fake"

    def __init__(self) -> None:
        self.calls: list[str] = []

    def demos(self, results) -> None:
        self.calls.append("demos")

    def fit(self, results) -> None:
        self.calls.append("gp-fit")

    def train_all(self, results) -> None:
        self.calls.append("train")

    def evaluate_stage(self, results, stage: str) -> None:
        self.calls.append(stage)


def test_stages_in_order() -> None:
    ex = FakeExecutor()
    r = run_study(build_plan(QUICK, set()), ex)
    assert ex.calls == list(STAGES)
    assert list(r.stage_seconds) == list(STAGES)
    assert r.executor == "fake" and r.profile["name"] == "quick"
