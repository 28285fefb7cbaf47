"""The banded LWR of DMP.fit against a dense computation straight from the formulas."""

from excavator_dmp_planner.demo import preprocess, synthetic_loading_demo
from excavator_dmp_planner.dmp import _KernelBand, basis_functions, DMP, DMPConfig
import numpy as np
import pytest

# (config, demos as synthetic_loading_demo keyword sets)
CASES = {
    'bench: 50 kernels, 1000 samples': (
        DMPConfig(), [{'rate_hz': 249.75}]),
    'planner: 100 kernels, K 400, alpha 5': (
        DMPConfig(n_basis=100, K=400.0, alpha=5.0),
        [{'duration': 5.5, 'noise_std': 1e-3, 'idle_before': 0.3, 'idle_after': 0.4}]),
    'wide kernels, no rest padding': (
        DMPConfig(n_basis=30, width_factor=1.0, rest_padding=0.0), [{}]),
    'narrow kernels, crossing at e^-75': (DMPConfig(n_basis=20, width_factor=300.0), [{}]),
    'two kernels': (DMPConfig(n_basis=2, alpha=1.0), [{}]),
    'more kernels than samples': (DMPConfig(n_basis=80), [{'duration': 1.0, 'rate_hz': 40}]),
    'three demos pooled': (
        DMPConfig(n_basis=40),
        [{'seed': 0, 'noise_std': 2e-3}, {'duration': 3.0, 'goal': (1.2, 6.1, 4.4, 1.1)},
         {'duration': 5.0, 'rate_hz': 50, 'jitter_s': 2e-3, 'idle_before': 0.4}]),
}


def dense_weights(demos, config):
    """Pooled LWR with every kernel evaluated at every sample (no band, no clipping)."""
    centers, widths = basis_functions(config.n_basis, config.alpha, config.width_factor)
    numerator, denominator = 0.0, 0.0
    for demo in demos:
        count = demo.t.shape[0]
        tau = demo.t[-1] - demo.t[0]
        pad = int(round(config.rest_padding * (count - 1)))
        s = np.exp(-config.alpha * demo.dt / tau * np.arange(count + pad))
        x0, g = demo.pos[0], demo.pos[-1]
        # f_target = (tau^2 x'' + D tau x') / K - (g - x) + (g - x0) s; at rest x = g.
        target = np.zeros((count + pad, demo.pos.shape[1]))
        target[:count] = (tau ** 2 * demo.acc + config.D * tau * demo.vel) / config.K
        target[:count] -= g - demo.pos
        target += np.outer(s, g - x0)
        psi = np.exp(-widths[:, None] * (s[None, :] - centers[:, None]) ** 2)
        numerator = numerator + psi @ (s[:, None] * target)
        denominator = denominator + psi @ (s * s)
    return (numerator / (denominator + config.ridge)[:, None]).T


@pytest.mark.parametrize('name', list(CASES))
def test_banded_regression_matches_dense_regression(name):
    config, specs = CASES[name]
    demos = [preprocess(*synthetic_loading_demo(**spec)) for spec in specs]
    reference = dense_weights(demos, config)
    weights = DMP.fit(demos, config=config).weights
    scale = np.abs(reference).max()
    np.testing.assert_allclose(weights, reference, rtol=1e-9, atol=1e-13 * scale)
    assert weights.flags['C_CONTIGUOUS']


@pytest.mark.parametrize('name', list(CASES))
def test_kernel_band_holds_every_activation_above_the_cut(name):
    config, specs = CASES[name]
    demo = preprocess(*synthetic_loading_demo(**specs[0]))
    centers, widths = basis_functions(config.n_basis, config.alpha, config.width_factor)
    count = demo.t.shape[0]
    padded_count = count + int(round(config.rest_padding * (count - 1)))
    coef = -config.alpha * demo.dt / (demo.t[-1] - demo.t[0])
    band = _KernelBand(coef, padded_count, centers, widths)
    s = np.exp(coef * np.arange(padded_count))
    np.testing.assert_array_equal(band.s, s)
    exact = np.exp(-widths[:, None] * (s[None, :] - centers[:, None]) ** 2)
    banded = band.dense(padded_count)
    inside = exact >= np.exp(-50.0)
    np.testing.assert_allclose(banded[inside], exact[inside], rtol=1e-12)
    assert np.all(banded[~inside] <= np.exp(-50.0))
    # The sums over the band are the dense sums.
    rows = np.random.default_rng(0).normal(size=(3, padded_count))
    padded, view = band.padded_rows(3)
    view[...] = rows
    np.testing.assert_allclose(band.sums(padded), rows @ banded.T, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('width_factor', [3.0, 300.0])
def test_fit_rms_is_the_plans_error_even_for_narrow_kernels(width_factor):
    # With width_factor 300 neighbouring kernels cross at e^-75: every sample between
    # them must still lie in some kernel's band, or the reproduction's f = sum w psi s /
    # sum psi would differ from the plan's (or be 0 / 0).
    demo = preprocess(*synthetic_loading_demo())
    dmp = DMP.fit([demo], config=DMPConfig(n_basis=20, width_factor=width_factor))
    plan = dmp.plan(demo.pos[0], demo.pos[-1], tau=demo.duration, dt=demo.dt)
    rms = np.sqrt(np.mean((plan.pos[:demo.t.shape[0]] - demo.pos) ** 2, axis=0))
    np.testing.assert_allclose(dmp.fit_rms, rms, rtol=1e-9)


def test_fit_gives_each_primitive_arrays_of_its_own():
    demo = preprocess(*synthetic_loading_demo())
    first = DMP.fit([demo])
    first.centers[:] = 0.0
    first.widths[:] = 0.0
    second = DMP.fit([demo])
    centers, widths = basis_functions(50, 4.0)
    np.testing.assert_array_equal(second.centers, centers)
    np.testing.assert_array_equal(second.widths, widths)
    goal = demo.pos[-1].copy()
    demo.pos[-1] += 1.0
    np.testing.assert_array_equal(second.g, goal)
    np.testing.assert_array_equal(second.demo_gs[0], goal)


def test_fit_refuses_weights_that_are_not_finite():
    # 1 / K overflows: the forcing targets, and so the weights, are infinite.
    with pytest.raises(ValueError, match='weights contains NaN or inf'):
        DMP.fit([synthetic_loading_demo()], config=DMPConfig(K=5e-324))


def test_fit_still_checks_dims():
    with pytest.raises(ValueError, match='unique'):
        DMP.fit([synthetic_loading_demo()], dims=('x', 'x', 'z', 'q'))
