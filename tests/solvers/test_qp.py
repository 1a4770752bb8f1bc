"""The condensed QP's per-step work and its disk cache (issue 13: QP-path overhead, start-up).

The fast path of :meth:`CondensedQP.solve` must compute the very floating-point numbers of
the plain formulas (the logs stay bit-identical): checked here against those formulas on
the states of a closed loop; the cache must hand back the matrices as they were derived.
"""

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


def test_fast_path_computes_the_plain_formulas_to_the_bit(cache):
    ctrl = config().build(PLANT)
    qp = ctrl.solver
    soft = 0
    for y in states():
        res = qp.solve(y, x_ref=ctrl.x_ref, u_ref=ctrl.u_ref)
        p = qp.params(y, ctrl.x_ref, ctrl.u_ref)
        f, Ep = qp.F @ p, qp.E[qp.rows] @ p
        assert np.array_equal(qp._bh[qp.N * qp.m:], np.minimum(qp.x_hi[qp.rows] - Ep, BIG))
        assert np.array_equal(qp._bl[qp.N * qp.m:], np.maximum(qp.x_lo[qp.rows] - Ep, -BIG))
        U = res.u_seq.reshape(-1)
        assert res.cost == float(U @ (0.5 * qp.H) @ U + f @ U + p @ (0.5 * qp.Y) @ p)
        x_pred = np.vstack([p[:2], (qp.G @ U + qp.E @ p).reshape(qp.N, 2)])
        assert np.array_equal(res.x_pred, x_pred)
        soft += res.path == "soft"
    assert soft  # the softened path was taken too


def test_references_and_disturbance_reach_p(cache):
    """References are written into p only when they change object; w resets to 0."""
    qp = config().build(PLANT).solver
    y, w = np.array([0.3, -0.2]), np.full(qp.N * 2, 0.01)
    xr1, xr2 = np.array([0.1, 0.0]), np.array([0.2, 0.0])
    for xr in (xr1, xr2):
        xr.flags.writeable = False
    for kw in ({"x_ref": xr1}, {"x_ref": xr1, "w": w}, {"x_ref": xr2}, {}, {"x_ref": [0.2, 0.0]}):
        res = qp.solve(y, **kw)
        p = qp.params(y, kw.get("x_ref"), None, kw.get("w"))
        assert np.array_equal(qp._p, p)
        U = res.u_seq.reshape(-1)
        assert res.cost == float(U @ (0.5 * qp.H) @ U + (qp.F @ p) @ U + p @ (0.5 * qp.Y) @ p)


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
