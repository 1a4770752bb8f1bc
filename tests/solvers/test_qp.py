"""The condensed QP's per-step work and its disk cache (issue 13: QP-path overhead, start-up).

The fast path of :meth:`CondensedQP.solve` (DAQP's data as ``M_x x̄ + c``) must hand DAQP the
numbers of the plain formulas (to rounding: the sums are grouped differently), and the
cost and prediction it computes when they are first read must be those of the plain
formulas for that solve's own ``(U, p)``, however many solves came after; the cache must
hand back the matrices as they were derived.
"""

import daqp
import numpy as np
import pytest

from rampc_cli.controllers.nmpc import NmpcConfig
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.solvers import qp as qpmod
from rampc_cli.solvers.daqp_workspace import BIG

PLANT = AircraftConfig(x0=[1.0, 1.0]).build()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("RAMPC_NO_QP_CACHE", raising=False)
    return tmp_path / "qp"


def config(**kw):
    return NmpcConfig(horizon=1.5, period=0.1, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1]), **kw)


def states(k=60, seed=0):
    return np.random.default_rng(seed).uniform(-2.5, 2.5, (k, 2))  # some outside X: soft path


def plain(qp, p):
    """DAQP's data (f, bupper, blower) by the plain formulas."""
    Ep = qp.E[qp.constrained_rows] @ p
    return (qp.F @ p, np.concatenate([qp.u_hi, np.minimum(qp.x_hi[qp.constrained_rows] - Ep, BIG)]),
            np.concatenate([qp.u_lo, np.maximum(qp.x_lo[qp.constrained_rows] - Ep, -BIG)]))


def test_fast_path_hands_daqp_the_plain_formulas(cache):
    ctrl = config().build(PLANT)
    qp = ctrl.solver
    results, soft = [], 0
    for y in states():
        res = qp.solve(y, x_ref=ctrl.x_ref, u_ref=ctrl.u_ref)
        p = qp.params(y, ctrl.x_ref, ctrl.u_ref)
        f, bh, bl = plain(qp, p)
        for got, want in ((qp._data.f, f), (qp._data.b_upper, bh), (qp._data.b_lower, bl)):
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)
        if res.path != "soft":  # the same QP solved cold by DAQP from the plain data
            ref = daqp.Model()
            ref.setup(np.ascontiguousarray(qp.H), f, qp.A_ineq, bh, bl)
            np.testing.assert_allclose(res.u_seq.reshape(-1), ref.solve()[0], atol=1e-9)
        soft += res.path == "soft"
        results.append((res, p))
    assert soft  # the softened path was taken too
    for res, p in results:  # read after all the later solves: each keeps its own (U, p)
        U = res.u_seq.reshape(-1)
        cost = float(U @ (0.5 * qp.H) @ U + (qp.F @ p) @ U + p @ (0.5 * qp.Y) @ p)
        assert res.cost == pytest.approx(cost, rel=1e-12, abs=1e-12)
        x_pred = np.vstack([p[:2], (qp.G @ U + qp.E @ p).reshape(qp.N, 2)])
        np.testing.assert_allclose(res.x_pred, x_pred, rtol=1e-13, atol=1e-13)


def test_references_and_disturbance_reach_p(cache):
    """References are taken as unchanged while they are the same read-only objects; w
    resets to 0 when not given; a list reference is read every time."""
    qp = config().build(PLANT).solver
    y, w = np.array([0.3, -0.2]), np.full(qp.N * 2, 0.01)
    xr1, xr2 = np.array([0.1, 0.0]), np.array([0.2, 0.0])
    for xr in (xr1, xr2):
        xr.flags.writeable = False
    for kw in ({"x_ref": xr1}, {"x_ref": xr1, "w": w}, {"x_ref": xr2}, {}, {"x_ref": [0.2, 0.0]},
               {"x_ref": [0.1, 0.0]}):
        res = qp.solve(y, **kw)
        p = qp.params(y, kw.get("x_ref"), None, kw.get("w"))
        np.testing.assert_allclose(qp._data.f, qp.F @ p, rtol=1e-14, atol=1e-14)
        U = res.u_seq.reshape(-1)
        assert res.cost == pytest.approx(float(U @ (0.5 * qp.H) @ U + (qp.F @ p) @ U
                                               + p @ (0.5 * qp.Y) @ p), rel=1e-12)


def test_cached_matrices_are_the_derived_ones(cache):
    spec = config().ocp_spec(PLANT)
    derived = qpmod._derive(spec)
    first = qpmod._matrices(spec)  # derives and stores
    assert len(list(cache.glob("*.npz"))) == 1
    loaded = qpmod._matrices(spec)
    for k, a in derived.items():
        assert np.array_equal(first[k], a) and np.array_equal(loaded[k], a)
        assert loaded[k].dtype == a.dtype
    for k in ("K", "Gall"):  # the QP takes views of these: same memory order, same BLAS calls
        assert loaded[k].flags.c_contiguous == derived[k].flags.c_contiguous


def test_cached_and_derived_qp_solve_alike(cache, monkeypatch):
    a = config().build(PLANT).solver  # fills the cache
    b = config().build(PLANT).solver  # loads it
    monkeypatch.setenv("RAMPC_NO_QP_CACHE", "1")
    c = config().build(PLANT).solver  # derives, never touches the cache
    for y in states(20, seed=1):
        ra, rb, rc = (s.solve(y) for s in (a, b, c))
        assert ra.cost == rb.cost == rc.cost
        assert np.array_equal(ra.x_pred, rb.x_pred) and np.array_equal(ra.x_pred, rc.x_pred)


def test_a_damaged_entry_is_derived_again(cache):
    spec = config().ocp_spec(PLANT)
    good = qpmod._matrices(spec)
    (entry,) = cache.glob("*.npz")
    with np.load(entry) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["K"] = arrays["K"] + 1.0  # edited, hash left as it was
    np.savez(entry, **arrays)
    again = qpmod._matrices(spec)
    assert np.array_equal(again["K"], good["K"])
    entry.write_bytes(b"not a zip")
    assert np.array_equal(qpmod._matrices(spec)["K"], good["K"])


def test_the_key_follows_the_problem(cache):
    base = qpmod._cache_key(config().ocp_spec(PLANT))
    assert qpmod._cache_key(config().ocp_spec(PLANT)) == base
    other = NmpcConfig(horizon=1.5, period=0.1, cost=dict(Q=[1, 2], R=[0.01], P=[1, 1]))
    assert qpmod._cache_key(other.ocp_spec(PLANT)) != base
    shorter = NmpcConfig(horizon=1.0, period=0.1, cost=dict(Q=[1, 1], R=[0.01], P=[1, 1]))
    assert qpmod._cache_key(shorter.ocp_spec(PLANT)) != base


def test_an_unwritable_cache_is_skipped(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(blocker))  # a file: no directory under it
    qp = config().build(PLANT).solver
    assert qp.solve(np.array([0.5, 0.5])).success


def test_unconstrained_problem_uses_the_cholesky_solve(cache):
    cfg = config(state_constraints=False, input_constraints=False, terminal_set="none")
    qp = cfg.build(PLANT).solver
    y = np.array([0.5, -0.5])
    res = qp.solve(y)
    p = qp.params(y)
    assert res.success and np.allclose(res.u_seq.reshape(-1), -np.linalg.solve(qp.H, qp.F @ p))
