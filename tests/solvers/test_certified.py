"""Certified bounds (rampc_cli.solvers.certified) against independent truth: hand-checked
interval enclosures, mpmath's outward-rounded ``iv`` context, closed-form norms of linear
plants, poly2's closed forms (docs/algorithms.md §6), and sampled values (a lower estimate
can never exceed a certified upper bound)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rampc_cli.guarantees.common import lipschitz_samples
from rampc_cli.registry import PLANTS
from rampc_cli.solvers.certified import (
    NotCertifiable,
    certify_constant,
    enclose,
    enclose_mpmath,
    i_mul,
    i_sq,
    sup_norm,
)

PLANT_TYPES = {cfg.model_fields["type"].default: cfg for cfg in PLANTS}


def box1(expr_of, lo, hi):
    """The enclosure of the scalar ``expr_of(x)`` over ``[lo, hi]``."""
    x = ca.SX.sym("x")
    LO, HI = enclose(ca.Function("e", [x], [expr_of(x)]), [[lo]], [[hi]])
    return float(LO[0, 0, 0]), float(HI[0, 0, 0])


def test_sin_on_zero_to_pi_is_zero_to_one_outward():
    lo, hi = box1(ca.sin, 0.0, np.pi)
    assert -1e-12 <= lo <= 0.0 and 1.0 <= hi <= 1.0 + 1e-12
    lo, hi = box1(ca.cos, 0.0, np.pi)  # cos(π) = −1 is inside, at an end point
    assert lo <= -1.0 and hi >= 1.0 and hi <= 1.0 + 1e-12
    lo, hi = box1(ca.sin, 0.1, 0.2)  # monotone piece: the end values, rounded outward
    assert lo <= np.sin(0.1) <= np.sin(0.2) <= hi and hi - lo < np.sin(0.2) - np.sin(0.1) + 1e-12


def test_dependency_x_times_x_against_the_square():
    a = (np.array([-1.0]), np.array([1.0]))
    lo, hi = i_mul(a, a)  # the product of two independent intervals: [−1, 1]
    assert lo[0] <= -1.0 and hi[0] >= 1.0
    lo, hi = i_sq(a)  # the square knows both factors are the same number
    assert lo[0] == 0.0 and 1.0 <= hi[0] <= 1.0 + 1e-15
    for e in (lambda x: x * x, lambda x: x ** 2):  # CasADi's graph has OP_SQ for both
        lo, hi = box1(e, -1.0, 1.0)
        assert lo == 0.0 and 1.0 <= hi <= 1.0 + 1e-15
    lo, hi = box1(lambda x: x * (x + 1) - x, -1.0, 1.0)  # x² written without a square: wider, still sound
    assert lo <= 0.0 and hi >= 1.0


@pytest.mark.parametrize("expr, lo, hi", [
    (lambda x: 1 / x, -1.0, 1.0),
    (lambda x: 1 / x, 0.0, 1.0),
    (lambda x: 3 / (x - 1), 0.0, 2.0),
    (lambda x: ca.sqrt(x), -1.0, 1.0),
    (lambda x: ca.tan(x), 1.0, 2.0),
    (lambda x: ca.log(x) * 0 + 1 / ca.sin(x), -0.5, 0.5),
])
def test_division_by_an_interval_containing_zero_is_unbounded(expr, lo, hi):
    a, b = box1(expr, lo, hi)
    assert a == -np.inf and b == np.inf


def test_log_at_zero_reaches_minus_infinity():
    lo, hi = box1(ca.log, 0.0, 1.0)
    assert lo == -np.inf and 0.0 <= hi <= 1e-15


def test_unbounded_sup_is_no_certificate():
    x = ca.SX.sym("x")
    c = sup_norm(ca.Function("f", [x], [1 / x]), [-1.0], [1.0], "inf", budget=0.5)
    assert c.upper == np.inf and not c.finite and c.summary().startswith("no certificate")


MIXED = [
    lambda z: ca.sin(z[0]) * ca.exp(z[1]) - z[0] / (2 + ca.cos(z[1])),
    lambda z: ca.sqrt(1 + z[0] ** 2) * ca.log(3 + z[1]) + z[0] ** 3 - 2 * z[1] ** 4,
    lambda z: ca.tanh(z[0] * z[1]) + ca.atan(z[1]) - ca.fabs(z[0] - z[1]) + ca.fmax(z[0], z[1]) ** 2,
    lambda z: (z[0] + 2.5) ** 1.5 - ca.cos(3 * z[0] + z[1]) / (1.5 + ca.sin(z[0])),
]


@pytest.mark.parametrize("k", range(len(MIXED)))
def test_the_enclosure_contains_every_sampled_value(k):
    """Never a wrong finite bound: values at random points of random boxes lie inside."""
    z = ca.SX.sym("z", 2)
    f = ca.Function("f", [z], [MIXED[k](z)])
    rng = np.random.default_rng(k)
    a = rng.uniform(-2, 2, (200, 2))
    b = a + rng.uniform(0, 1.5, (200, 2)) ** 2
    LO, HI = enclose(f, a, b)
    t = rng.uniform(0, 1, (200, 50, 2))
    pts = a[:, None, :] + t * (b - a)[:, None, :]
    vals = np.asarray(f.map(200 * 50)(pts.reshape(-1, 2).T), float).reshape(200, 50)
    assert np.all(LO[:, 0, 0][:, None] <= vals) and np.all(vals <= HI[:, 0, 0][:, None])


@pytest.mark.parametrize("k", [0, 1])
def test_numpy_walk_agrees_with_mpmath_iv(k):
    """The same natural interval extension in mpmath's outward-rounded ``iv`` context: the numpy
    enclosure contains it up to mpmath's own rounding and is no wider than 1e-9 relative."""
    z = ca.SX.sym("z", 2)
    f = ca.Function("f", [z], [MIXED[k](z)])
    rng = np.random.default_rng(10 + k)
    for _ in range(20):
        a = rng.uniform(-1, 1, 2)
        b = a + rng.uniform(0, 1, 2)
        LO, HI = enclose(f, a[None], b[None])
        ref = enclose_mpmath(f, a, b)[0]
        lo_m, hi_m = float(ref.a), float(ref.b)
        tol = 1e-9 * (1 + abs(lo_m) + abs(hi_m))
        assert LO[0, 0, 0] <= lo_m + 1e-14 * (1 + abs(lo_m)) and HI[0, 0, 0] >= hi_m - 1e-14 * (1 + abs(hi_m))
        assert abs(LO[0, 0, 0] - lo_m) <= tol and abs(HI[0, 0, 0] - hi_m) <= tol


def test_an_operation_without_an_interval_rule_is_refused():
    x = ca.SX.sym("x")
    with pytest.raises(NotCertifiable):
        enclose(ca.Function("f", [x], [ca.fmod(x, 0.3)]), [[0.0]], [[1.0]])


@pytest.mark.parametrize("plant_type", ["aircraft", "double_integrator"])
@pytest.mark.parametrize("norm", ["2", "inf"])
def test_linear_plants_certify_the_matrix_norms(plant_type, norm):
    plant = PLANT_TYPES[plant_type].example().build()
    order = 2 if norm == "2" else np.inf
    for what, M in (("l_x", plant.A), ("l_u", plant.B)):
        c = certify_constant(plant.f, plant.X, plant.U, what, norm)
        exact = float(np.linalg.norm(M, order))
        assert c.converged and c.lower <= exact * (1 + 1e-12) and exact <= c.upper <= exact * 1.05 + 1e-12
    # f_max of a linear f: the largest ‖Ax + Bu‖ over the vertices of X × U (a convex function)
    c = certify_constant(plant.f, plant.X, plant.U, "f_max", norm)
    V = np.array(np.meshgrid(*zip(np.r_[plant.X.lower, plant.U.lower], np.r_[plant.X.upper, plant.U.upper]))).reshape(
        plant.n + plant.m, -1).T
    vmax = max(np.linalg.norm(plant.A @ v[:plant.n] + plant.B @ v[plant.n:], order) for v in V)
    assert c.lower <= vmax * (1 + 1e-12) and vmax <= c.upper <= vmax * 1.05 + 1e-12


def test_poly2_closed_forms_in_the_infinity_norm():
    """∂f/∂x = [[0.2x1, −0.25], [0.5, −0.3x2²]]: sup ‖·‖∞ = 8; max ‖f‖∞ = 15 (manual page)."""
    plant = PLANT_TYPES["poly2"].example().build()
    for what, exact in (("l_x", 8.0), ("f_max", 15.0)):
        c = certify_constant(plant.drift, plant.X, None, what, "inf")
        assert c.lower <= exact <= c.upper <= exact * 1.05 and c.converged
    c = certify_constant(plant.f, plant.X, plant.U, "l_u", "2")  # B = diag(2, 1): exactly 2
    assert c.lower == c.upper == 2.0


@pytest.mark.parametrize("plant_type", sorted(PLANT_TYPES))
def test_the_certified_upper_is_above_the_sampled_lower_on_every_plant(plant_type):
    plant = PLANT_TYPES[plant_type].example().build()
    seen_x, seen_u, _ = lipschitz_samples(plant, pairs=4000)
    cx = certify_constant(plant.f, plant.X, plant.U, "l_x", "2")
    cu = certify_constant(plant.f, plant.X, plant.U, "l_u", "2")
    assert seen_x <= cx.upper * (1 + 1e-9) and seen_u <= cu.upper * (1 + 1e-9)
    assert cx.lower <= cx.upper and cu.lower <= cu.upper


def test_twolink_l_x_is_certified_above_the_local_search():
    """The given 213.3 is below the local search's 230.38 at x = (−π, −0.1545, 2, −2)."""
    plant = PLANT_TYPES["twolink"].example().build()
    c = certify_constant(plant.drift, plant.X, None, "l_x", "inf")
    x = ca.SX.sym("x", 4)
    J = ca.Function("J", [x], [ca.jacobian(plant.drift(x), x)])
    at = float(np.linalg.norm(np.asarray(J([-np.pi, -0.1545, 2, -2]), float), np.inf))
    assert at == pytest.approx(230.38, abs=0.01)
    assert 213.3 < at <= c.lower <= c.upper and c.upper >= 230.38 and c.converged


def test_a_jump_turns_the_mean_value_form_off_and_stays_sound():
    """``floor`` has derivative 0 where it is smooth; the mean-value form would miss its jumps."""
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.floor(x) + 0.1 * x])
    from rampc_cli.solvers.certified import Program

    assert not Program.of(f).continuous
    c = sup_norm(f, [0.0], [3.5], "inf", budget=2.0)
    assert c.lower <= 3.35 <= c.upper  # the sup is floor(3.5) + 0.35 at x = 3.5


def test_fabs_keeps_the_mean_value_form_and_is_sound():
    z = ca.SX.sym("z", 2)
    f = ca.Function("f", [z], [ca.vertcat(ca.fabs(z[0] - z[1]) + z[0] * z[1], ca.fmax(z[0], -z[1]))])
    c = sup_norm(f, [-1.0, -2.0], [2.0, 1.0], "2", budget=3.0)
    rng = np.random.default_rng(0)
    P = rng.uniform([-1, -2], [2, 1], (20000, 2))
    vals = np.asarray(f.map(len(P))(P.T), float)
    assert np.linalg.norm(vals, axis=0).max() <= c.upper and c.lower <= c.upper


def test_certificates_are_cached_per_plant_and_norm():
    """A sweep checks once per point: the same plant (rebuilt) and norm reuse the certificate."""
    a = PLANT_TYPES["poly2"].example().build()
    b = PLANT_TYPES["poly2"].example().build()
    c1 = certify_constant(a.drift, a.X, None, "l_x", "inf")
    assert certify_constant(b.drift, b.X, None, "l_x", "inf") is c1
    assert certify_constant(b.drift, b.X, None, "l_x", "2") is not c1
