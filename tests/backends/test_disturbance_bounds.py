"""The analytic bounds of the built-in disturbances (Assumption 1 (2.4)–(2.5)) against the
disturbance itself evaluated densely: never below what Δ reaches, and equal to it where the
bound is stated exact."""

import itertools

import numpy as np
import pytest

from rampc_cli.backends.disturbances import (
    AffineStateConfig,
    SinusoidConfig,
    build_disturbance,
    delta_bounds,
)

LO, HI = np.array([-2.0, -1.0]), np.array([2.0, 3.0])
SIN = SinusoidConfig(amplitude=[1.0, -0.5], frequency=0.2, phase=0.3, offset=[0.1, 0.4])
AFF = AffineStateConfig(matrix=[[0.3, 0.1], [0.0, -0.2]], plus=SIN)


def dense(spec, norm):
    delta = build_disturbance(spec, 2)
    ts = np.linspace(0.0, 10.0, 4001)
    xs = [np.array(v) for v in itertools.product(*zip(LO, HI))] + [np.zeros(2)]
    order = np.inf if norm == "inf" else 2
    sup = max(np.linalg.norm(delta(t, x), order) for t in ts for x in xs)
    at_zero = max(np.linalg.norm(delta(t, np.zeros(2)), order) for t in ts)
    rate = max(np.linalg.norm(delta(t1, xs[0]) - delta(t0, xs[0]), order) / (t1 - t0)
               for t0, t1 in zip(ts[:-1], ts[1:]))
    return sup, at_zero, rate


@pytest.mark.parametrize("norm", ["2", "inf"])
def test_sinusoid_bounds_are_its_suprema(norm):
    b = delta_bounds(SIN, LO, HI, norm)
    sup, at_zero, rate = dense(SIN, norm)
    assert b.exact and b.lip_x == 0 and b.dx == (0.0, 0.0)
    assert b.sup == pytest.approx(sup, rel=1e-5) and b.at_zero == pytest.approx(at_zero, rel=1e-5)
    assert b.lip_t == pytest.approx(rate, rel=1e-3) and b.dt[1] == b.lip_t


def test_affine_bounds_cover_the_dense_truth_and_add_the_matrix_norm():
    b = delta_bounds(AFF, LO, HI)
    sup, at_zero, _ = dense(AFF, "2")
    assert sup <= b.sup and not b.exact
    assert b.at_zero == pytest.approx(delta_bounds(SIN, LO, HI).at_zero)
    M = np.array(AFF.matrix)
    assert b.lip_x == pytest.approx(np.linalg.svd(M, compute_uv=False)[0])
    assert b.dx[1] == pytest.approx(b.lip_x)


def test_a_list_is_bounded_by_the_triangle_inequality_and_none_by_zero():
    both = delta_bounds([SIN, AFF], LO, HI)
    a, s = delta_bounds(AFF, LO, HI), delta_bounds(SIN, LO, HI)
    assert both.sup == pytest.approx(a.sup + s.sup) and both.lip_t == pytest.approx(a.lip_t + s.lip_t)
    assert delta_bounds(None, LO, HI).sup == 0.0
