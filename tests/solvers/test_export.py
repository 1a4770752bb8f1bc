"""`rampc export`: the explicit law as C99, compiled with the system compiler, called through
ctypes on 10 000 parameters and compared with the online QP (DAQP) to 1e-9."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rampc_cli.scenario import load_scenario
from rampc_cli.solvers.explicit.export import write_c

ROOT = Path(__file__).resolve().parents[2]
CC = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc/gcc) on this machine: "
                              "the exported source cannot be compiled and checked here")


def _compile(out: Path, name: str = "rampc_law"):
    so = out / f"lib{name}.so"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-shared",
                    "-fPIC", "-o", str(so), str(out / f"{name}.c")], check=True,
                   capture_output=True, text=True)
    lib = ctypes.CDLL(str(so))
    f = getattr(lib, f"{name}_evaluate")
    f.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    f.restype = ctypes.c_int
    return lib, f


def _check_against_online(f, ctrl, n=10000, seed=4):
    part, online = ctrl.partition, ctrl.online
    rng = np.random.default_rng(seed)
    thetas = rng.uniform(part.theta_lo, part.theta_hi, size=(n, part.d))
    u = np.zeros(ctrl.m)
    hint = np.full(len(getattr(part, "blocks", [0])), -1, np.int32)
    agree, worst = 0, 0.0
    for th in np.ascontiguousarray(thetas):
        th = np.ascontiguousarray(th)
        rc = f(th.ctypes.data, u.ctypes.data, hint.ctypes.data)
        res = online.solve(th)
        assert (rc == 0) == res.success, f"feasibility disagrees at θ={th.tolist()}"
        if rc == 0:
            worst = max(worst, float(np.max(np.abs(u - res.z[:ctrl.m]))))
            agree += 1
    assert worst < 1e-9, worst
    return agree


@needs_cc
def test_exported_pincherx_law_compiles_and_matches_the_online_qp(tmp_path):
    env = {**os.environ, "RAMPC_CACHE_DIR": str(tmp_path / "cache")}
    scn_path = ROOT / "scenarios" / "pincherx_reach.yaml"
    proc = subprocess.run([sys.executable, "-m", "rampc_cli", "export", str(scn_path), "--out",
                           str(tmp_path / "c")], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "3 block(s) (complete)" in proc.stdout
    readme = (tmp_path / "c" / "README.md").read_text()
    assert "worst-case multiply-adds" in readme and "rampc_law_evaluate" in readme
    lib, f = _compile(tmp_path / "c")
    assert lib.rampc_law_n_blocks() == 3 and lib.rampc_law_n_theta() == 6 and lib.rampc_law_n_u() == 3
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAMPC_CACHE_DIR", env["RAMPC_CACHE_DIR"])  # the partition just exported
        scn = load_scenario(str(scn_path))
        ctrl = scn.controller.build(scn.plant.build())
    assert ctrl.partition.info["source"] == "cache"
    assert _check_against_online(f, ctrl) > 5000


@needs_cc
@pytest.mark.parametrize("separable", ["true", "false"])
def test_exported_poly2_law_matches_the_online_qp(tmp_path, monkeypatch, separable):
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path / "cache"))
    scn = load_scenario(str(ROOT / "scenarios" / "poly2_eampc.yaml"),
                        [f"controller.explicit.separable={separable}", "controller.explicit.samples=5000"])
    ctrl = scn.controller.build(scn.plant.build())
    write_c(ctrl.partition, tmp_path / "c", name="poly2_law")
    _, f = _compile(tmp_path / "c", "poly2_law")
    assert _check_against_online(f, ctrl) > 4000


def test_export_refuses_a_controller_without_an_explicit_law(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "rampc_cli", "export",
                           str(ROOT / "scenarios" / "poly2_nmpc.yaml"), "--out", str(tmp_path / "c")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "only eampc" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "c").exists()
