"""The ``multisine`` disturbance and noise (the candidates of ``rampc falsify``): their analytic
bounds hold against the signals evaluated densely, and are reached where the peaks align."""

import numpy as np
import pytest

from rampc_cli.backends.disturbances import MultisineConfig, build_disturbance, delta_bounds
from rampc_cli.backends.noise import MultisineNoiseConfig

MS = MultisineConfig(amplitudes=[[0.3, -0.2], [0.1, 0.25]], frequencies=[0.2, 1.3],
                     phases=[[0.0, 1.0], [2.0, -0.5]], offset=[0.05, -0.1])


@pytest.mark.parametrize("norm", ["2", "inf"])
def test_multisine_bounds_cover_the_dense_signal(norm):
    b = delta_bounds(MS, [-1, -1], [1, 1], norm)
    delta = build_disturbance(MS, 2)
    ts = np.linspace(0.0, 50.0, 200_001)
    vals = np.array([delta(t, None) for t in ts[::10]])
    order = np.inf if norm == "inf" else 2
    assert np.linalg.norm(vals, order, axis=1).max() <= b.sup
    d = np.array([delta(t, None) for t in ts[:20001]])
    rate = np.linalg.norm(np.diff(d, axis=0), order, axis=1).max() / (ts[1] - ts[0])
    assert rate <= b.dt[1] and b.lip_t == b.dt[1] and b.lip_x == 0.0
    # by hand: per state Σ|a| + |c| = (0.45, 0.55); rates 2π(0.2·0.3 + 1.3·0.1), 2π(0.2·0.2 + 1.3·0.25)
    top = np.array([0.45, 0.55])
    assert b.sup == pytest.approx(np.linalg.norm(top, order))
    assert b.dt[1] == pytest.approx(np.linalg.norm(2 * np.pi * np.array([0.19, 0.365]), order))


def test_aligned_peaks_reach_the_bound():
    one = MultisineConfig(amplitudes=[[0.5], [0.25]], frequencies=[1.0, 3.0], phases=[[0.0], [0.0]])
    b = delta_bounds(one, [-1], [1])
    assert build_disturbance(one, 1)(0.25, None)[0] == pytest.approx(0.5 - 0.25)  # sin(3π/2) = −1
    assert b.sup == pytest.approx(0.75) and not b.exact


def test_multisine_noise_stays_in_its_radius_and_ignores_the_seed():
    cfg = MultisineNoiseConfig(amplitudes=[[0.02, 0.01], [0.01, -0.03]], frequencies=[0.1, 0.37],
                               offset=[0.005, 0.0])
    a = cfg.build(2, np.random.default_rng(0))
    b = cfg.build(2, np.random.default_rng(99))
    xs = np.array([a() for _ in range(5000)])
    assert np.array_equal(xs[:50], np.array([b() for _ in range(50)]))
    assert np.linalg.norm(xs, axis=1).max() <= cfg.radius() == pytest.approx(np.hypot(0.035, 0.04))


def test_a_wrong_shape_is_one_problem_naming_the_field():
    bad = MultisineConfig(amplitudes=[[0.1, 0.2, 0.3]], frequencies=[0.1, 0.2])
    assert any("[amplitudes] must be K×n = 2×2" in p for p in bad.size_problems(2, 1))
    assert any("[frequencies]" in p for p in MultisineConfig(amplitudes=[[1.0]], frequencies=[0.0]).size_problems(1, 1))
