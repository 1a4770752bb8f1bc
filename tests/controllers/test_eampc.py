"""EAMPC (Yang 2021, Ch. 4): tightening, estimator, explicit mp-QP vs online QP, cache, runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rampc_cli.controllers.eampc import (
    DiscreteAdaptiveEstimator,
    EampcController,
    max_norm_over_box,
    node_bounds,
)
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import execute
from rampc_cli.scenario import load_scenario
from rampc_cli.solvers.explicit import build as mpqp_build
from rampc_cli.solvers.explicit.blocks import BlockPartition, split
from rampc_cli.solvers.explicit.build import BuildSettings, build_partition
from rampc_cli.solvers.explicit.mpqp import Partition

ROOT = Path(__file__).resolve().parents[2]
POLY2 = ROOT / "scenarios" / "poly2_eampc.yaml"


def scenario(path, *sets):
    return load_scenario(str(path), list(sets))


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """A private cache for this module ($RAMPC_CACHE_DIR: scenarios cannot choose it)."""
    path = tmp_path_factory.mktemp("rampc-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAMPC_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="module")
def poly2(cache_dir):
    """The poly2_eampc controller (tightening: example, the problem whose 143 regions PPOPT
    confirmed) with its whole 4-parameter partition (separable: false) built once into a
    fresh cache."""
    scn = scenario(POLY2, "controller.tightening=example", "controller.explicit.separable=false")
    plant = scn.plant.build()
    ctrl = scn.controller.build(plant)
    assert ctrl.partition.info["source"] == "computed"
    assert isinstance(ctrl.partition, Partition)
    return scn, plant, ctrl


def _explicit_equals_online(part, online, qp, n=20000, seed=12345):
    """Explicit law vs DAQP on ``n`` uniform parameters: same feasibility, plans to 1e-9."""
    rng = np.random.default_rng(seed)
    thetas = rng.uniform(part.theta_lo, part.theta_hi, size=(n, part.d))
    regions, U0 = part.evaluate_batch(thetas)
    n_feasible = 0
    for th, rb, u0b in zip(thetas, regions, U0):
        res = online.solve(th)
        r, U = part.evaluate(th, hint=-1)
        assert res.success == (r >= 0), f"feasibility disagrees at θ={th.tolist()}"
        assert r == rb
        if res.success:
            n_feasible += 1
            assert np.max(np.abs(U - res.z)) < 1e-9
            assert np.max(np.abs(u0b - res.z[:qp.n_out])) < 1e-9
            assert qp.violation(th, U) < 1e-7
    return n_feasible


# --------------------------------------------------------------------------- tightening


def test_poly2_tightened_sets_from_scenario_constants():
    """(4.13), (4.19)–(4.21): theory (the default, (4.21) as printed) gives ‖x‖∞ ≤ 5, 4.708,
    4.413, 3.970, 3.378 (ε_1 = 2Tφ(T)); example gives §4.7's 5, 4.85, 4.56, 4.12, 3.52."""
    scn = scenario(POLY2, "controller.solver=online")
    assert scn.controller.tightening == "theory"
    plant = scn.plant.build()
    ctrl = EampcController(scn.controller, plant)
    t = ctrl.tight
    assert t.l_x == 2.5 and t.f_max == 12.5 and t.bu_max == 10.0
    Tphi = 0.05 * 56.25 * (0.05 + 0.002)  # φ(τ) = 56.25(τ+0.002)
    assert t.T * t.phi(t.T) == pytest.approx(Tphi)
    assert t.Lambda == pytest.approx(2.97)
    assert t.guaranteed and t.eps[1] == pytest.approx(2 * Tphi)
    # (4.21) term by term: ε_i = (i+1)Tφ(T) + Σ_{p<i} pTΛ
    for i in range(1, 5):
        assert t.eps[i] == pytest.approx((i + 1) * Tphi + sum(p * 0.05 * 2.97 for p in range(i)))
    assert np.round(5.0 - t.eps, 3).tolist() == [5.0, 4.708, 4.413, 3.970, 3.378]
    ex = EampcController(scn.controller.model_copy(update={"tightening": "example"}), plant).tight
    assert not ex.guaranteed
    assert np.round(5.0 - ex.eps, 2).tolist() == [5.0, 4.85, 4.56, 4.12, 3.52]
    # uniform (the dissertation's choice): the tightest set at every node 1..N
    lo, hi = node_bounds(scn.controller, plant.X, t)
    assert np.allclose(hi, 5.0 - t.eps[-1]) and np.allclose(lo, -hi)
    # per step: X̄_i at node i
    per = scn.controller.model_copy(update={"node_sets": "per_step"})
    lo, hi = node_bounds(per, plant.X, t)
    assert np.round(hi[:, 0], 3).tolist() == [4.708, 4.413, 3.970, 3.378]
    none = scn.controller.model_copy(update={"tightening": "none"})
    assert np.allclose(node_bounds(none, plant.X, EampcController(none, plant).tight)[1], 5.0)


def test_renamed_and_scenario_chosen_keys_are_refused_with_the_fix():
    from rampc_cli.config.errors import ScenarioError

    for sets, want in ((["controller.period=0.05"], "renamed: write `T:`"),
                       (["controller.gamma=0.04"], "renamed: write `Gamma:`"),
                       (["controller.tightening=uniform"], "moved to `node_sets:`"),
                       (["controller.explicit.cache_dir=/tmp/x"], "RAMPC_CACHE_DIR")):
        with pytest.raises(ScenarioError, match=want.replace("`", ".")):
            scenario(POLY2, *sets)


def test_max_norm_over_box():
    B = np.diag([2.0, 1.0])
    assert max_norm_over_box(B, [-5, -5], [5, 5], "inf") == 10.0
    assert max_norm_over_box(B, [-5, -5], [5, 5], "2") == pytest.approx(np.hypot(10, 5))
    assert max_norm_over_box(np.eye(2), [-5, -5], [5, 5], "inf") == 5.0


# --------------------------------------------------------------------------- estimator


def test_estimator_reproduces_4_11_4_12_by_hand():
    """n = 1, f(x) = 2x, B = 1, T = 0.5, Γ = 0.5; values worked out by hand."""
    est = DiscreteAdaptiveEstimator(lambda x: 2 * x, [[1.0]], T=0.5, Gamma=0.5)
    sigma, eps = est.measure([1.0])  # x̂_0 = x_0: ε_0 = 0, σ_0 = f(1) = 2
    assert eps.tolist() == [0.0] and sigma.tolist() == [2.0]
    assert est.apply([1.0]).tolist() == [2.5]  # x̂_1 = 0 + 1 + 0.5·1 + 0.5·2
    sigma, eps = est.measure([2.0])  # ε_1 = 0.5, σ_1 = −(0.5/0.5)·0.5 + f(2) = 3.5
    assert eps.tolist() == [0.5] and sigma.tolist() == [3.5]
    assert est.apply([-1.0]).tolist() == [3.5]  # x̂_2 = 0.25 + 2 − 0.5 + 1.75
    sigma, eps = est.measure([3.0])
    assert eps.tolist() == [0.5] and sigma.tolist() == [5.5]


# --------------------------------------------------------------------------- the mp-QP


@pytest.mark.slow
def test_condensed_problem3_matches_direct_prediction(poly2):
    _, plant, ctrl = poly2
    rng = np.random.default_rng(3)
    theta = rng.uniform(-2, 2, 4)
    U = rng.uniform(-5, 5, 8)
    x, s = theta[:2], theta[2:]
    T, B, Q = 0.05, plant.input_matrix, 0.25 * np.eye(2)
    xs, J = [x], 0.0
    for i in range(4):
        u = U[2 * i:2 * i + 2]
        J += T * (xs[-1] @ Q @ xs[-1] + u @ Q @ u)  # riemann: T·ℓ
        xs.append(xs[-1] + T * B @ u + T * s)
    J += xs[-1] @ Q @ xs[-1]
    pred = (ctrl.cond["Sx"] @ theta + ctrl.cond["Su"] @ U).reshape(5, 2)
    assert np.allclose(pred, np.array(xs))
    assert ctrl.qp.cost(theta, U) == pytest.approx(J)


def test_explicit_equals_online_on_random_parameters(poly2):
    _, _, ctrl = poly2
    part = ctrl.partition
    assert part.info["complete"] and part.n_regions == 143  # PPOPT's count for this problem
    assert _explicit_equals_online(part, ctrl.online, ctrl.qp) >= 8000


def test_separable_poly2_blocks_are_found_from_the_matrices_and_agree(poly2):
    """poly2's mp-QP decouples per state (B, Q, R, P diagonal, box constraints): two blocks
    θ = (x1, σ1), (x2, σ2) whose partitions multiply to the same 143 regions; the blockwise
    law equals the online QP on 20 000 parameters."""
    scn, plant, whole = poly2
    ctrl = scn.controller.model_copy(update={"explicit": scn.controller.explicit.model_copy(
        update={"separable": True})}).build(plant)
    part = ctrl.partition
    assert isinstance(part, BlockPartition)
    assert [b.p.tolist() for b in part.blocks] == [[0, 2], [1, 3]]
    assert [b.u.tolist() for b in part.blocks] == [[0, 2, 4, 6], [1, 3, 5, 7]]
    assert part.info["complete"] and part.info["product_regions"] == 143
    assert _explicit_equals_online(part, ctrl.online, ctrl.qp) >= 8000
    # a coupling entry in H makes it one block again (detection looks at the numbers)
    from dataclasses import replace

    H = ctrl.qp.H.copy()
    H[0, 1] = H[1, 0] = 1e-3
    assert len(split(replace(ctrl.qp, H=H))) == 1


def test_theory_problem_region_count_by_two_independent_builds(cache_dir):
    """tightening: theory (the default) is another mp-QP; its count is re-established by two
    independent explorations: the whole 4-parameter build and the product of the two 2-D
    blocks must agree (PPOPT's 143 was for the example problem)."""
    scn = scenario(POLY2, "controller.explicit.separable=false")
    plant = scn.plant.build()
    whole = scn.controller.build(plant).partition
    blocks = scenario(POLY2).controller.build(plant).partition
    assert whole.info["complete"] and blocks.info["complete"]
    assert whole.n_regions == blocks.info["product_regions"] == 143


def test_point_location_returns_the_region_whose_inequalities_hold(poly2):
    _, _, ctrl = poly2
    part = ctrl.partition
    rng = np.random.default_rng(7)
    thetas = rng.uniform(part.theta_lo * 1.1, part.theta_hi * 1.1, size=(2000, part.d))
    ref = Partition(part.d, part.nu, part.n_out, part.theta_lo, part.theta_hi, part.A, part.b,
                    part.offsets, part.K, part.k, part.active, part.info, kernel="numpy")
    worst = np.array([[np.max(part.region_rows(r)[0] @ th - part.region_rows(r)[1])
                       for r in range(part.n_regions)] for th in thetas[:300]])
    for j, th in enumerate(thetas):
        r = part.locate(th)
        assert r == part.locate(th, hint=(r + 5) % part.n_regions) or r < 0
        if r >= 0:
            A, b = part.region_rows(r)
            assert np.all(A @ th - b <= part.tol)
        elif j < 300:
            assert np.all(worst[j] > part.tol)  # no region holds θ
        assert (ref.locate(th) >= 0) == (r >= 0)
    assert np.array_equal(ref.locate_batch(thetas) >= 0, part.locate_batch(thetas) >= 0)


def test_second_build_loads_the_cached_partition(poly2, cache_dir, monkeypatch):
    _, _, ctrl = poly2
    entry = Path(ctrl.partition.info["cache_path"])
    assert entry.parent == cache_dir / "mpqp" and entry.exists()

    def no_rebuild(self):
        raise AssertionError("the partition was recomputed instead of loaded")

    monkeypatch.setattr(mpqp_build._Builder, "run", no_rebuild)
    ex = ctrl.cfg.explicit
    again = build_partition(ctrl.qp, BuildSettings(max_regions=ex.max_regions, time_limit=ex.time_limit,
                                                   samples=ex.samples), cache_dir=cache_dir)
    assert again.info["source"] == "cache"
    assert again.info["load_time_s"] < 1.0
    assert again.n_regions == ctrl.partition.n_regions
    assert np.array_equal(again.A, ctrl.partition.A) and np.array_equal(again.K, ctrl.partition.K)
    # the key is the problem data: another parameter box (or sample budget) is another entry
    from dataclasses import replace

    wider = replace(ctrl.qp, theta_hi=ctrl.qp.theta_hi + 1.0)
    assert wider.key(samples=ex.samples, seed=0) != ctrl.partition.info["key"]
    assert ctrl.qp.key(samples=ex.samples, seed=0) == ctrl.partition.info["key"]


def test_partial_partition_is_exact_where_it_has_regions(poly2, tmp_path):
    _, _, ctrl = poly2
    part = build_partition(ctrl.qp, BuildSettings(max_regions=3, samples=2000), cache_dir=tmp_path)
    assert not part.info["complete"] and "region limit" in part.info["reason"]
    assert part.n_regions == 3
    rng = np.random.default_rng(0)
    hits = 0
    for th in rng.uniform(part.theta_lo, part.theta_hi, size=(500, part.d)):
        r, U = part.evaluate(th, hint=-1)
        if r >= 0:
            hits += 1
            assert np.max(np.abs(U - ctrl.online.solve(th).z)) < 1e-6
    assert hits > 0


# --------------------------------------------------------------------------- closed loop


def _run(tmp_path, path, *sets):
    scn = scenario(path, *sets)
    out = execute(scn, tmp_path / "runs", rerun="off")
    assert out.status == "completed", out.error
    return out, read_mcap(out.run_dir.mcap)


def test_poly2_eampc_short_run_without_violation(poly2, cache_dir, tmp_path):
    """The shipped scenario (theory tightening, separable law): built on the first run, loaded
    on the second; every update explicit, nothing violated."""
    _run(tmp_path / "first", POLY2, "duration=0.1")
    out, log = _run(tmp_path, POLY2, "duration=1.0")
    m = out.metrics
    assert m["updates"] == 20 and m["fallbacks"] == 0 and m["explicit_share"] == 1.0
    assert all(v == 0.0 for k, v in m.items() if k.startswith("max_violation."))
    paths = log.field("/controller/status", "path")
    assert set(paths) == {"explicit"} and set(log.field("/controller/status", "region")) == {"known"}
    assert min(log.field("/controller/region", "region")) >= 0
    events = " ".join(e["message"] for e in log.messages["/controller/event"])
    assert "2 independent blocks, regions 11 (θ[0, 2]), 13 (θ[1, 3]) (product 143), loaded from cache" in events
    assert "feasible share" in events and "worst case per update" in events and "complete" in events
    assert not [e for e in log.messages["/controller/event"] if e["level"] == "warning"]
    # σ_0 = f(x_0) (ε_0 = 0) and the logged estimate follows (4.11)–(4.12)
    _, sig = log.series("/estimator/sigma", "sigma")
    _, x = log.series("/truth/x", "x")
    x0 = x[0]
    assert np.allclose(sig[0], [0.1 * x0[0] ** 2 - 0.25 * x0[1], 0.5 * x0[0] - 0.1 * x0[1] ** 3])
    # from x0 = (3.5, −3.5) the samples move inside X̄_N = {‖x‖∞ ≤ 3.378}
    assert np.abs(x[1:]).max() <= 3.378
    json.dumps(m)  # metrics stay JSON-able


def test_auto_falls_back_to_online_outside_a_partial_partition(cache_dir, tmp_path):
    out, log = _run(tmp_path, POLY2, "duration=0.5", "controller.explicit.max_regions=1",
                    "controller.explicit.samples=500")
    paths = log.field("/controller/status", "path")
    assert "online" in paths and out.metrics["fallbacks"] == 0
    levels = {e["level"]: e["message"] for e in log.messages["/controller/event"]}
    assert "INCOMPLETE" in levels["warning"] and "online DAQP QP" in levels["warning"]
    regions = log.field("/controller/region", "region")
    assert all((r >= 0) == (p == "explicit") for r, p in zip(regions, paths))
    # the same facts as fields, once, and the line `rampc run` prints from them
    (law,) = log.messages["/controller/explicit_law"]
    assert law["complete"] is False and 0 < law["coverage"] < 1 and law["n_regions"] >= 1
    assert law["reason"] and f"incomplete ({law['reason']})" in law["summary"]
    assert f"covers {law['coverage']:.0%} of the feasible" in law["summary"]
    from rampc_cli.cli.main import readable_info

    assert readable_info(levels["warning"], False, law) == law["summary"]
    assert readable_info(levels["warning"], True, law) == levels["warning"]  # -v: the event


def test_explicit_only_applies_shifted_plan_outside_the_partition(cache_dir, tmp_path):
    scn = scenario(POLY2, "controller.solver=explicit", "controller.explicit.max_regions=1",
                   "controller.explicit.samples=500")
    plant = scn.plant.build()
    ctrl = scn.controller.build(plant)
    ctrl.reset()
    cmd = ctrl.step(0.0, np.array([3.5, -3.5]))
    assert cmd.info["/controller/status"]["path"] in ("explicit", "terminal_law")
    cmd = ctrl.step(0.05, np.array([4.9, 4.9]))  # infeasible for the tightened problem
    assert cmd.info["/controller/status"]["path"] in ("shifted_fallback", "terminal_law")
    assert plant.U.contains(cmd.u)


# --------------------------------------------------------------------------- plants


def test_twolink_hamiltonian_form_matches_lagrangian_mechanics():
    from rampc_cli.plants.twolink import PARAMS, TwolinkConfig, gravity, mass_matrix

    plant = TwolinkConfig(x0=[1.0, -2.0, 0.0, 0.0]).build()
    rng = np.random.default_rng(1)
    for _ in range(5):
        th, dth, tau = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 2)
        M = np.array(mass_matrix(th))
        p = M @ dth
        xdot = plant.f_numpy(np.r_[th, p], tau)
        assert np.allclose(xdot[:2], dth)
        # M θ̈ + V(θ, θ̇) + G = τ for the elbow arm: V from the Christoffel symbols
        h = PARAMS["m2"] * PARAMS["L1"] * PARAMS["lm2"] * np.sin(th[1])
        V = np.array([-h * (2 * dth[0] * dth[1] + dth[1] ** 2), h * dth[0] ** 2])
        ddth = np.linalg.solve(M, tau - V - np.array(gravity(th)).ravel())
        dM = np.array(mass_matrix(th + 1e-7 * dth) - mass_matrix(th)) / 1e-7  # Ṁ
        assert np.allclose(xdot[2:], M @ ddth + dM @ dth, atol=1e-5)  # ṗ = d(Mθ̇)/dt
    assert np.allclose(plant.f_numpy(np.zeros(4), np.zeros(2)), 0.0)
    assert np.allclose(plant.input_matrix, np.vstack([np.zeros((2, 2)), np.eye(2)]))


def test_shipped_eampc_scenarios_validate():
    for name in ("poly2_eampc", "poly2_nmpc", "twolink_eampc"):
        scn = scenario(ROOT / "scenarios" / f"{name}.yaml")
        assert scn.name == name
    with pytest.raises(Exception, match="sigma_box"):
        scenario(POLY2, "controller.explicit.sigma_box={lower: [0], upper: [1]}")


# --------------------------------------------------------------------------- grow


@pytest.mark.parametrize("separable", ["false", "true"])
def test_grow_makes_the_second_run_fully_explicit(tmp_path, monkeypatch, separable):
    """explicit.grow (partial enumeration): a one-region partition grows the critical regions
    of the θ the first run meets; the second run (same cache) is 100 % explicit, with the
    same inputs as the first (the grown law is the online optimum)."""
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path / "cache"))
    sets = ("duration=1.0", f"controller.explicit.separable={separable}", "controller.explicit.grow=true",
            "controller.explicit.max_regions=1", "controller.explicit.samples=500")
    first, log1 = _run(tmp_path / "a", POLY2, *sets)
    second, log2 = _run(tmp_path / "b", POLY2, *sets)
    assert first.metrics["grown_regions"] > 0 and first.metrics["explicit_share"] < 1.0
    assert "grown" in log1.field("/controller/status", "region")
    assert first.metrics["fallbacks"] == 0
    assert second.metrics["explicit_share"] == 1.0 and second.metrics["grown_regions"] == 0
    assert np.allclose(log1.series("/plant/u", "u")[1], log2.series("/plant/u", "u")[1], atol=1e-8)
    events = " ".join(log2.field("/controller/event", "message"))
    assert "grown online where the system goes" in events


def test_twolink_grow_second_run_is_fully_explicit(tmp_path, monkeypatch):
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path / "cache"))
    path = ROOT / "scenarios" / "twolink_eampc.yaml"
    sets = ("duration=2.0", "controller.explicit.separable=false", "controller.explicit.grow=true",
            "controller.explicit.max_regions=1", "controller.explicit.samples=300")
    _run(tmp_path / "a", path, *sets)
    second, _ = _run(tmp_path / "b", path, *sets)
    assert second.metrics["explicit_share"] == 1.0


# --------------------------------------------------------------------------- reports


def test_figure_partition_prints_the_complexity_report(cache_dir, tmp_path):
    from click.testing import CliRunner

    from rampc_cli.cli.main import cli

    res = CliRunner().invoke(cli, ["figure", "partition", str(POLY2), "--out", str(tmp_path / "p.png"),
                                   "--axes", "0,2"])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "block 0: θ[0, 2], 4 decisions, 11 regions" in out and "block 1: θ[1, 3], 4 decisions, 13 regions" in out
    assert "product partition 143" in out and "of the box" in out
    assert "worst case per evaluation: 212 multiply-adds + 104 comparisons" in out
    assert "share of updates served explicitly: n/a" in out and (tmp_path / "p.png").is_file()


def test_progress_bar_only_on_a_terminal(capsys):
    from rampc_cli.solvers.explicit.build import _progress

    assert _progress("x", None) is None  # pytest's stderr is not a terminal
    bar = _progress("x", True)
    assert bar is not None and bar.desc == "x"
    bar.close()


def test_an_older_runs_controller_dict_is_migrated_not_reinterpreted():
    """Runs recorded before the renames (period, gamma, tightening: uniform) still rebuild
    (figure sigma): ``migrate_legacy`` maps them to what those runs computed."""
    from rampc_cli.analysis.figures.eampc import lemma1_phi0
    from rampc_cli.controllers.eampc import EampcConfig, migrate_legacy

    old = {"type": "eampc", "horizon": 0.2, "period": 0.05, "gamma": 0.04,
           "cost": {"Q": [0.25, 0.25], "R": [0.25, 0.25], "P": [0.25, 0.25]},
           "l_x": 2.5, "f_max": 12.5, "tightening": "uniform",
           "explicit": {"cache_dir": "/somewhere", "samples": 100}}
    cfg = EampcConfig.model_validate(migrate_legacy(old))
    assert (cfg.T, cfg.Gamma, cfg.tightening, cfg.node_sets) == (0.05, 0.04, "example", "uniform")
    plant = scenario(POLY2).plant.build()
    phi0, norm = lemma1_phi0({"controller": old}, plant)
    assert phi0 == pytest.approx(56.25 * 0.002) and norm == "inf"  # φ(0) = l_x(f_max+‖Bu‖)ΓT
