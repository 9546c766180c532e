"""Stochastic driving with the policy's standard deviations scaled (`--std-scale`): the
samples, the evaluation's plumbing, the CLI and the job's parameters."""

from __future__ import annotations

import json
from typing import Any

import pytest
import torch

from workers.cli.main import main
from workers.rl import mixture
from workers.rl.mixture import MixtureParams


def test_a_scaled_sample_is_the_same_draw_farther_from_the_mean() -> None:
    mean = torch.tensor([[[0.2, -0.1]]], dtype=torch.float64).expand(4, 1, 2)
    var = torch.tensor([[[0.01, 0.04]]], dtype=torch.float64).expand(4, 1, 2)
    p = MixtureParams(torch.zeros(4, 1, dtype=torch.float64), mean, var)
    one = mixture.sample(p, torch.Generator().manual_seed(3))
    three = mixture.sample(p, torch.Generator().manual_seed(3), std_scale=3.0)
    assert torch.allclose(three - mean[:, 0], 3.0 * (one - mean[:, 0]))
    # One factor per action: steering's spread kept, torque's halved, the same draw.
    pair = mixture.sample(p, torch.Generator().manual_seed(3), std_scale=(1.0, 0.5))
    assert torch.allclose(pair[:, 0], one[:, 0])
    assert torch.allclose(pair[:, 1] - mean[:, 0, 1], 0.5 * (one[:, 1] - mean[:, 0, 1]))


def _drive_recording(monkeypatch: pytest.MonkeyPatch, scale: str) -> tuple[int, list[Any]]:
    """`drivelab evaluate --pretrained` for one stochastic round at `--std-scale scale`, and
    the factors every sample was drawn with."""
    scales: list[Any] = []
    real = mixture.sample

    def recording(p: MixtureParams, generator: Any = None, std_scale: Any = 1.0) -> Any:
        scales.append(std_scale)
        return real(p, generator, std_scale)

    monkeypatch.setattr(mixture, "sample", recording)
    rc = main(["evaluate", "--pretrained", "--rounds", "1", "--mode", "stochastic",
               "--std-scale", scale, "--no-scorecard", "--json"])  # fmt: skip
    return rc, scales


def test_the_cli_drives_with_the_scale_and_reports_it(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, scales = _drive_recording(monkeypatch, "2.5")
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["std_scale"] == 2.5 and out["steps"] > 0
    assert len(scales) >= out["steps"]  # one sample a step (the last one is not recorded)
    assert set(scales) == {2.5}


@pytest.mark.parametrize("bad", ["0", "-1", "nan"])
def test_a_scale_that_is_not_positive_is_one_line(
    bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", "--pretrained", "--rounds", "1", "--std-scale", bad]) == 2
    err = capsys.readouterr().err
    assert "std_scale must be a positive number" in err and "Traceback" not in err


def test_the_evaluation_job_takes_the_scale() -> None:
    from pydantic import ValidationError

    from workers.jobs.params import EvaluateParams

    assert EvaluateParams(run_id=1).std_scale == 1.0
    assert EvaluateParams(run_id=1, std_scale=2.0).std_scale == 2.0
    with pytest.raises(ValidationError, match="std_scale"):
        EvaluateParams(run_id=1, std_scale=0)


def test_the_cli_takes_one_factor_per_control(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, scales = _drive_recording(monkeypatch, "1.0,0.5")
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["std_scale"] == [1.0, 0.5]
    assert set(scales) == {(1.0, 0.5)}
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--pretrained", "--std-scale", "1,2,3"])
    assert exit_info.value.code == 2
    assert "steering's and torque's" in capsys.readouterr().err
    assert main(["evaluate", "--pretrained", "--rounds", "1", "--std-scale", "1,0"]) == 2
    assert "one per action" in capsys.readouterr().err
