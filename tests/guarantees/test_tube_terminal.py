"""Tube MPC's recursive feasibility (issue 23): the terminal set is computed (O_∞ of A + BK)
and certified control invariant inside X ⊖ Z; the box X ⊖ Z of aircraft_tube is not."""

import numpy as np
import pytest

from conftest import SCENARIOS
from rampc_cli.controllers.tube import TubeController, TubeDesign
from rampc_cli.guarantees.check import check_scenario
from rampc_cli.scenario import load_scenario

ITEM = "terminal set control-invariant inside X ⊖ Z"
SCN = str(SCENARIOS / "aircraft_tube.yaml")


def item(check, name):
    [it] = [i for i in check.items if i.name == name]
    return it


def test_box_terminal_set_of_aircraft_tube_is_not_control_invariant():
    scn = load_scenario(SCN, sets=["controller.terminal_invariant=none"])
    c = check_scenario(scn)
    it = item(c, ITEM)
    assert it.verdict.startswith("fails") and it.how == "analytic" and not c.guaranteed
    # independent truth: at the corner (1.182, 1.312) of X ⊖ Z no v ∈ U ⊖ KZ (a grid of
    # 40 001 inputs, no LP) keeps A_d z + B_d v in the box; best margin −0.0929 (the issue's)
    d = TubeDesign.compute(scn.controller, scn.plant.build())
    z = d.x_hi[-1]
    vs = np.linspace(d.u_lo[0], d.u_hi[0], 40001)
    nxt = (d.Ad @ z)[None, :] + vs[:, None] * d.Bd[:, 0][None, :]
    best = np.max(np.min(np.c_[d.x_hi[-1] - nxt, nxt - d.x_lo[-1]], axis=1))
    assert best == pytest.approx(-0.0929, abs=2e-4)
    assert "-0.09285" in it.value


def test_shipped_aircraft_tube_imposes_a_certified_invariant_terminal_set():
    scn = load_scenario(SCN)
    c = check_scenario(scn)
    it = item(c, ITEM)
    assert it.verdict == "holds" and it.how == "analytic" and c.guaranteed, c.verdict
    d = TubeDesign.compute(scn.controller, scn.plant.build())
    P = d.terminal
    assert P is not None
    # independent truth: 5000 points of P; v = Kz lies in U ⊖ KZ and A_d z + B_d v stays in P;
    # P's vertices lie in X ⊖ Z
    rng = np.random.default_rng(1)
    pts = rng.uniform(d.x_lo[-1], d.x_hi[-1], size=(60000, 2))
    pts = pts[np.all(pts @ P.H.T <= P.h, axis=1)][:5000]
    assert len(pts) == 5000
    v = pts @ d.K.T
    assert np.all(v >= d.u_lo - 1e-12) and np.all(v <= d.u_hi + 1e-12)
    nxt = pts @ (d.Ad + d.Bd @ d.K).T
    assert np.all(nxt @ P.H.T <= P.h + 1e-12)
    V = P.vertices()
    assert np.all(V >= d.x_lo[0] - 1e-9) and np.all(V <= d.x_hi[0] + 1e-9)


def test_every_tube_plan_ends_in_the_terminal_set():
    scn = load_scenario(SCN)
    plant = scn.plant.build()
    ctl = TubeController(scn.controller, plant)
    P = ctl.design.terminal
    rng = np.random.default_rng(2)
    solved = 0
    for y in rng.uniform(-1.2, 1.2, size=(60, 2)):
        ctl.reset()
        cmd = ctl.step(0.0, y)
        if cmd.info["/controller/status"]["path"] != "qp":
            continue
        solved += 1
        zN = np.asarray(cmd.info["/controller/prediction"]["x"])[-1]
        assert np.all(P.H @ zN <= P.h + 1e-9)
    assert solved >= 20
