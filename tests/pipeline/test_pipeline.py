"""The pipeline's functions over files and arrays: the expert cache, the evaluation env,
the comparison with the human."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.rl.test_real_sim import flat_reference
from workers.errors import UserError
from workers.pipeline.evaluation import compare_with_human, evaluation_env
from workers.pipeline.expert import EXPERT_DIR, human_band, is_cached, training_expert
from workers.rl.config import TrainConfig


def test_training_expert_is_built_once_and_then_read_from_the_run_folder(tmp_path: Path) -> None:
    ref = flat_reference(tmp_path / "ref.npz")
    config = TrainConfig(reference_path=str(ref), rsi_speed_kmh=(40.0, 50.0))
    out = tmp_path / "run"
    first = training_expert(config, out)
    assert is_cached(out) and (out / EXPERT_DIR / "reference.npz").is_file()
    ref.unlink()  # the cache is what a resumed run reads, not the source
    again = training_expert(config, out)
    np.testing.assert_array_equal(first.reference.D_mean, again.reference.D_mean)
    np.testing.assert_array_equal(first.rsi.station_m, again.rsi.station_m)
    assert again.rsi.speed_range_kmh == (40.0, 50.0)
    band = human_band(again)
    assert "human_gp" not in band and band["D_mean"].dtype == np.float32
    with pytest.raises(UserError, match="does not exist"):
        training_expert(config, tmp_path / "other")


def test_the_evaluation_env_is_one_car_without_reward_or_autoreset() -> None:
    env = evaluation_env("paper", "paper17", None, rounds=3)
    assert env.num_envs == 1
    env.reset(seed=0, options={"reset_mask": np.ones(1, dtype=bool)})
    _, reward, _, _, info = env.step(np.zeros((1, 2)))
    assert np.all(reward == 0.0) and int(info["rounds_completed"][0]) == 0


def test_no_gp_comparison_without_the_human_gp_or_two_rounds() -> None:
    trace = {"s": np.arange(10.0), "station_in_lap": np.arange(10.0), "D": np.zeros(10),
             "V": np.zeros(10)}  # fmt: skip
    assert compare_with_human(trace, np.zeros(10, dtype=int), {"human_gp": b"x"}) == (None, None)
    assert compare_with_human(trace, np.arange(10) // 5, {}) == (None, None)


def test_cache_folder_is_in_the_stores_home(monkeypatch, tmp_path) -> None:
    from db.engine import DEFAULT_HOME, StoreSettings
    from workers.pipeline.cache import DEFAULT_HOME as PIPELINE_HOME
    from workers.pipeline.cache import cache_dir

    assert Path(PIPELINE_HOME) == DEFAULT_HOME
    monkeypatch.setenv("DRIVELAB_HOME", str(tmp_path))
    assert cache_dir("scorecard") == StoreSettings().home_dir / "cache" / "scorecard"
    monkeypatch.delenv("DRIVELAB_HOME")
    assert cache_dir("x").parent.parent == StoreSettings().home_dir
