"""The grouped LML is the exact full-data LML; the kernel is scikit-learn's."""

from __future__ import annotations

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel

from workers.gp.grouped import blocks_lml, group_onto_grid, make_blocks, rq_kernel, within_node_lml


def _sklearn_kernel(c: float, ell: float, alpha: float, noise: float):
    return ConstantKernel(c) * RationalQuadratic(length_scale=ell, alpha=alpha) + WhiteKernel(noise)


def test_rq_kernel_matches_sklearn_values_and_gradients() -> None:
    x = np.linspace(0.0, 200.0, 25)[:, None]
    c, ell, alpha = 1.7, 33.0, 0.8
    theta = np.log([c, ell, alpha, 0.1])
    k, grad = rq_kernel((x - x.T) ** 2, theta, with_grad=True)
    kernel = ConstantKernel(c) * RationalQuadratic(length_scale=ell, alpha=alpha)
    k_ref, grad_ref = kernel(x, eval_gradient=True)
    np.testing.assert_allclose(k, k_ref, rtol=1e-12)
    # scikit-learn orders hyperparameters by name: constant, alpha, length_scale.
    np.testing.assert_allclose(grad[..., 0], grad_ref[..., 0], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(grad[..., 2], grad_ref[..., 1], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(grad[..., 1], grad_ref[..., 2], rtol=1e-10, atol=1e-14)


def test_grouped_lml_equals_exact_lml_for_points_on_the_grid() -> None:
    rng = np.random.default_rng(1)
    nodes = np.arange(60) * 2.0
    # Three rounds at every node plus a few extra repeats: duplicates at identical inputs.
    s = np.concatenate([nodes, nodes, nodes, nodes[::7]])
    y = np.sin(s / 15.0) + 0.3 * rng.standard_normal(s.size)
    z = (y - y.mean()) / y.std()
    data, step = group_onto_grid(s, z, 2.0, float(nodes[-1]), periodic=False)
    assert step == 2.0
    xu = data.x_m
    blocks = make_blocks([(np.arange(xu.size), xu)], data, [1.0])
    for c, ell, alpha, noise in [(1.0, 20.0, 1.0, 0.1), (0.5, 8.0, 3.0, 0.4)]:
        theta = np.log([c, ell, alpha, noise])
        value, grad = blocks_lml(blocks, theta)
        w_value, w_grad = within_node_lml(data, theta)
        exact = GaussianProcessRegressor(
            _sklearn_kernel(c, ell, alpha, noise), optimizer=None, normalize_y=True
        ).fit(s[:, None], y)
        ref, ref_grad = exact.log_marginal_likelihood(exact.kernel_.theta, eval_gradient=True)
        assert abs((value + w_value) - ref) < 1e-8 * max(1.0, abs(ref))
        ours = np.array([grad[0], grad[2], grad[1], grad[3] + w_grad])
        np.testing.assert_allclose(ours, ref_grad, rtol=1e-7, atol=1e-8)
