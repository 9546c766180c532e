"""GAE against a hand-computed example."""

from __future__ import annotations

import numpy as np

from workers.rl.gae import compute_gae

R = np.array([[1.0], [2.0], [3.0]])
V = np.array([[0.5], [1.0], [1.5]])
V_NEXT = np.array([[1.0], [1.5], [2.0]])
G, LAM = 0.9, 0.8  # γλ = 0.72


def _gae(term: list[bool], trunc: list[bool]) -> np.ndarray:
    t = np.array(term)[:, None]
    u = np.array(trunc)[:, None]
    adv, ret = compute_gae(R, V, V_NEXT, t, u, G, LAM)
    np.testing.assert_allclose(ret, adv + V)
    return adv[:, 0]


def test_gae_without_episode_end() -> None:
    # δ = r + γ V' − V = 1.4, 2.35, 3.3;  A2 = 3.3, A1 = 2.35 + .72 · 3.3, A0 = 1.4 + .72 · A1
    np.testing.assert_allclose(_gae([False] * 3, [False] * 3), [4.80272, 4.726, 3.3])


def test_gae_terminal_step_bootstraps_nothing() -> None:
    # terminated at t = 1: δ1 = 2 − 1 = 1, no carry from t = 2 into t = 1
    np.testing.assert_allclose(_gae([False, True, False], [False] * 3), [2.12, 1.0, 3.3])


def test_gae_truncated_step_bootstraps_its_final_state() -> None:
    # truncated at t = 1: δ1 keeps γ V(final) = 0.9 · 1.5 but the next episode does not leak
    np.testing.assert_allclose(_gae([False] * 3, [False, True, False]), [3.092, 2.35, 3.3])


def test_gae_columns_are_independent_cars() -> None:
    r = np.hstack([R, 2 * R])
    v = np.hstack([V, 2 * V])
    vn = np.hstack([V_NEXT, 2 * V_NEXT])
    z = np.zeros((3, 2), bool)
    adv, _ = compute_gae(r, v, vn, z, z, G, LAM)
    np.testing.assert_allclose(adv[:, 1], 2 * adv[:, 0])
