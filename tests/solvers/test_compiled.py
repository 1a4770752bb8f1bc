"""Compiled CasADi functions (issue 26 item 4): LAMPC's SQP compiled to C gives the
interpreted solver's iterates on real solves; the library is kept in a private cache,
hash-checked before it is loaded, and a tampered or foreign entry is refused and rebuilt."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yaml

from conftest import SCENARIOS
from rampc_cli.controllers.lampc import LampcConfig
from rampc_cli.plants.crane import CraneConfig
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario
from rampc_cli.solvers import compiled

LAMPC = yaml.safe_load((SCENARIOS / "crane_lampc.yaml").read_text())
needs_cc = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")


@pytest.fixture(autouse=True)
def _jit_on(monkeypatch):
    """The rest of the suite runs with ``RAMPC_NO_JIT=1`` (tests/conftest.py); here the
    compiled path is the subject."""
    monkeypatch.delenv("RAMPC_NO_JIT", raising=False)


def lampc(**changes):
    cfg = LampcConfig.model_validate({**LAMPC["controller"], **changes})
    plant = CraneConfig(**{k: LAMPC["plant"][k] for k in ("x0", "x_max", "u_max")}).build()
    return cfg.build(plant)


def small_function():
    x = ca.SX.sym("x", 3)
    return ca.Function("poly", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[2]) - x[0] ** 3)])


@needs_cc
def test_compiled_sqp_closed_loop_is_the_interpreted_one_and_deterministic(tmp_path):
    """The shipped crane_lampc run through the real runner (MCAP read back), compiled twice
    and interpreted once: the same inputs, paths, iteration counts and sample times."""
    logs = {}
    for name, jit in (("jit", True), ("jit_again", True), ("interpreted", False)):
        scn = Scenario.model_validate({**LAMPC, "duration": 3.0,
                                       "controller": {**LAMPC["controller"], "jit": jit}})
        out = execute(scn, tmp_path / name, rerun="off")
        assert out.status == "completed", out.error
        logs[name] = read_mcap(out.run_dir.mcap)
    for other in ("jit_again", "interpreted"):
        t_a, u_a = logs["jit"].series("/plant/u", "u")
        t_b, u_b = logs[other].series("/plant/u", "u")
        assert np.array_equal(t_a, t_b) and len(t_a) > 20
        np.testing.assert_allclose(u_a, u_b, rtol=0, atol=1e-9)
        for key in ("path", "iterations", "status"):
            assert logs["jit"].field("/controller/status", key) == logs[other].field("/controller/status", key)
    assert set(logs["jit"].field("/controller/status", "path")) == {"sqp"}


@needs_cc
@pytest.mark.parametrize("sqp_max_iter", [1, 50])
def test_compiled_sqp_reports_the_interpreted_exit(sqp_max_iter):
    """Converged and out-of-iterations solves: the compiled SQP's success, status, iteration
    count and solution equal the interpreted solver's stats() and solution."""
    fast, ref = lampc(sqp_max_iter=sqp_max_iter), lampc(sqp_max_iter=sqp_max_iter, jit=False)
    assert fast.nlp.jit and not ref.nlp.jit
    x0 = np.asarray(LAMPC["plant"]["x0"], float)
    zw = fast.pack(*fast.law_rollout(x0))
    for y in (x0, np.array([0.5, -0.3, 0.1, 0.2]), np.array([-0.2, 0.1, -0.05, 0.0])):
        a, b = fast.nlp.solve_sqp(y, zw[fast.nlp.nz_x:]), ref.nlp.solve_sqp(y, zw[ref.nlp.nz_x:])
        assert (a.success, a.status, a.iterations) == (b.success, b.status, b.iterations)
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-9)
        assert a.cost == pytest.approx(b.cost, rel=1e-12)
    if sqp_max_iter == 1:
        assert not a.success and a.status == "Maximum_Iterations_Exceeded" and a.iterations == 1
    else:
        assert a.success and a.status == "Solve_Succeeded"


def _entry(root: Path) -> Path:
    (so,) = (root / "casadi").glob("*.so")
    return so


@needs_cc
@pytest.mark.parametrize("damage", ["flipped_byte", "replaced_library", "world_writable", "symlink"])
def test_tampered_cache_entry_is_refused_and_rebuilt(tmp_path, capsys, damage):
    f = small_function()
    x = np.array([0.3, -1.2, 0.5])
    want = np.asarray(f(x), float)
    first = compiled.compile_functions([f], cache_root=tmp_path)
    assert first.note == "built (hash recorded)"
    so = _entry(tmp_path)
    recorded = (so.with_suffix(".sha256")).read_text().strip()
    assert hashlib.sha256(so.read_bytes()).hexdigest() == recorded
    assert oct(os.stat(tmp_path / "casadi").st_mode & 0o777) == "0o700"
    compiled._LOADED.clear()
    again = compiled.compile_functions([f], cache_root=tmp_path)
    assert again.note == "loaded from the cache (hash verified)"
    if damage == "flipped_byte":
        data = bytearray(so.read_bytes())
        data[len(data) // 2] ^= 0xFF
        so.write_bytes(bytes(data))
    elif damage == "replaced_library":  # another valid library under the entry's name
        other = compiled.compile_functions([ca.Function("poly", [ca.SX.sym("x", 3)], [ca.SX.zeros(2)])],
                                           cache_root=tmp_path / "elsewhere")
        so.write_bytes(other.path.read_bytes())
    elif damage == "world_writable":
        os.chmod(so, 0o666)
    else:
        target = tmp_path / "planted.so"
        target.write_bytes(so.read_bytes())
        so.unlink()
        so.symlink_to(target)
    capsys.readouterr()
    compiled._LOADED.clear()
    rebuilt = compiled.compile_functions([f], cache_root=tmp_path)
    assert "refused" in rebuilt.note and rebuilt.note.endswith("rebuilt")
    err = capsys.readouterr().err
    assert err.startswith("warning: compiled CasADi functions: cache entry") and "refused" in err
    assert not so.is_symlink() and oct(os.stat(so).st_mode & 0o777) == "0o600"
    assert hashlib.sha256(so.read_bytes()).hexdigest() == so.with_suffix(".sha256").read_text().strip()
    np.testing.assert_array_equal(np.asarray(rebuilt.functions[0](x), float), want)


@needs_cc
def test_cache_folder_open_to_others_is_not_used(tmp_path, capsys):
    (tmp_path / "casadi").mkdir(mode=0o777)
    os.chmod(tmp_path / "casadi", 0o777)
    out = compiled.compile_functions([small_function()], cache_root=tmp_path)
    assert out is not None and "cache refused" in out.note
    assert "open to other users" in capsys.readouterr().err
    assert list((tmp_path / "casadi").iterdir()) == []  # nothing written into it


def test_no_compiler_falls_back_to_the_interpreted_sqp_with_one_info_line(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("PATH", str(tmp_path))  # neither cc nor gcc
    ctrl = lampc()
    assert not ctrl.nlp.jit
    x0 = np.asarray(LAMPC["plant"]["x0"], float)
    first = ctrl.step(0.0, x0)
    infos = [m for level, m in first.events if level == "info"]
    assert infos == ["LAMPC SQP interpreted (not compiled): no C compiler (cc, gcc or $CC)"]
    assert first.info["/controller/status"]["path"] == "sqp"
    assert not ctrl.step(first.t_next, x0 * 0.9).events  # once, at the first sample


def test_generated_source_over_the_cap_is_not_compiled(monkeypatch, tmp_path):
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compiled, "MAX_SOURCE", 1000)
    ctrl = lampc()
    assert not ctrl.nlp.jit and "kB (> 1 kB" in ctrl.nlp.jit_note
    assert not list(tmp_path.rglob("*.so"))


def test_jit_off_by_config_or_environment(monkeypatch):
    assert not lampc(jit=False).nlp.jit and lampc(jit=False).nlp.jit_note is None
    monkeypatch.setenv("RAMPC_NO_JIT", "1")
    ctrl = lampc()
    assert not ctrl.nlp.jit and "RAMPC_NO_JIT" in ctrl.nlp.jit_note


def test_unexpected_generated_source_is_refused_by_the_patch():
    with pytest.raises(ValueError, match="convergence block"):
        compiled.sqpmethod_exit_patch("int main(void) { return 0; }")
