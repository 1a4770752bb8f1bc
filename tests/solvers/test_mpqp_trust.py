"""The partition cache and the C kernel are not trusted blindly (integrity hash, private
kernel directory, hash-checked library); a scenario cannot choose where rampc writes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rampc_cli.scenario import load_scenario
from rampc_cli.solvers.explicit import cache as mpqp_cache
from rampc_cli.solvers.explicit import kernel as mpqp_kernel
from rampc_cli.solvers.explicit.build import BuildSettings, build_partition

ROOT = Path(__file__).resolve().parents[2]
POLY2 = ROOT / "scenarios" / "poly2_eampc.yaml"


@pytest.fixture(scope="module")
def qp():
    scn = load_scenario(str(POLY2), ["controller.solver=online"])
    return scn.controller.build(scn.plant.build()).qp


SETTINGS = BuildSettings(samples=2000)


def _rewrite(path: Path, rehash: bool, **changes) -> None:
    """Edit a cache entry's arrays (``rehash``: also recompute its integrity hash)."""
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data.update(changes)
    if rehash:
        data["sha256"] = mpqp_cache.digest(data, str(data["info"]))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **data)


@pytest.mark.parametrize("damage", ["scaled_law", "nan_law_rehashed", "bad_offsets_rehashed",
                                    "flipped_bytes", "truncated"])
def test_tampered_cache_entry_is_detected_and_rebuilt(qp, tmp_path, damage):
    first = build_partition(qp, SETTINGS, cache_dir=tmp_path)
    path = Path(first.info["cache_path"])
    if damage == "scaled_law":
        with np.load(path) as z:
            K = z["K"] * 1000.0
        _rewrite(path, rehash=False, K=K)
    elif damage == "nan_law_rehashed":
        with np.load(path) as z:
            k = z["k"].copy()
        k[0, 0] = np.nan
        _rewrite(path, rehash=True, k=k)
    elif damage == "bad_offsets_rehashed":
        with np.load(path) as z:
            off = z["offsets"].copy()
        off[-1] += 10 ** 6  # would read far past the rows in the C kernel
        _rewrite(path, rehash=True, offsets=off)
    elif damage == "flipped_bytes":
        raw = bytearray(path.read_bytes())
        for i in range(len(raw) // 3, len(raw) // 3 + 64):
            raw[i] ^= 0xFF
        path.write_bytes(bytes(raw))
    else:
        path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    again = build_partition(qp, SETTINGS, cache_dir=tmp_path)
    assert again.info["source"] == "computed", "a damaged entry was used"
    assert "rejected" in again.info["cache_warning"] or "unreadable" in again.info["cache_warning"]
    assert np.array_equal(again.K, first.K) and np.array_equal(again.b, first.b)
    third = build_partition(qp, SETTINGS, cache_dir=tmp_path)  # the rebuilt entry is good again
    assert third.info["source"] == "cache" and not third.info.get("cache_warning")


def test_controller_reports_a_rebuilt_cache_entry_as_a_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("RAMPC_CACHE_DIR", str(tmp_path))
    scn = load_scenario(str(POLY2), ["controller.explicit.samples=2000"])
    plant = scn.plant.build()
    ctrl = scn.controller.build(plant)
    for b in ctrl.partition.parts:
        _rewrite(Path(b.info["cache_path"]), rehash=False, K=b.K * 2.0)
    again = scn.controller.build(plant)
    warnings = [m for lvl, m in again.build_events if lvl == "warning"]
    assert warnings and "integrity hash mismatch" in warnings[0] and "rebuilt" in warnings[0]


def _kernel_in_subprocess(cache: Path, code: str = "") -> subprocess.CompletedProcess:
    prog = ("from rampc_cli.solvers.explicit import kernel as k\n"
            "lib = k.c_kernel()\n"
            "print(k.STATUS['kernel'], k.STATUS['path'], '|', k.STATUS['note'])\n" + code)
    env = {**os.environ, "RAMPC_CACHE_DIR": str(cache)}
    env.pop("RAMPC_NO_C_KERNEL", None)
    return subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True,
                          timeout=120, env=env)


needs_cc = pytest.mark.skipif(
    not (mpqp_kernel.shutil.which(os.environ.get("CC", "cc")) or mpqp_kernel.shutil.which("gcc")),
    reason="no C compiler on this machine: the kernel is never built, numpy locates instead")


@needs_cc
def test_planted_kernel_is_not_loaded(tmp_path):
    cache = tmp_path / "cache"
    out = _kernel_in_subprocess(cache)
    assert out.returncode == 0 and out.stdout.startswith("c "), out.stderr
    kdir = cache / "kernels"
    assert (os.stat(kdir).st_mode & 0o777) == 0o700
    so = kdir / f"pointloc-{mpqp_kernel.TAG}.so"
    # plant a library that would run code at load time (a constructor writing a marker)
    marker = tmp_path / "PWNED"
    src = tmp_path / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void f(void) '
                   f'{{ FILE* fh = fopen("{marker}", "w"); if (fh) fclose(fh); }}\n'
                   "int rampc_locate(void){return -1;} int rampc_evaluate(void){return -1;}\n"
                   "void rampc_evaluate_batch(void){}\n")
    subprocess.run([mpqp_kernel.shutil.which("cc") or "gcc", "-shared", "-fPIC", "-o", str(so),
                    str(src)], check=True)
    out = _kernel_in_subprocess(cache)
    assert out.returncode == 0, out.stderr
    assert not marker.exists(), "the planted library was loaded"
    assert "built" in out.stdout  # rebuilt over the planted file, hash recorded anew
    # the old shared temp folder is never looked at
    import tempfile

    shared = Path(tempfile.gettempdir()) / f"rampc-kernels-{os.getuid()}"
    assert str(shared) not in out.stdout


@needs_cc
def test_kernel_directory_open_to_others_is_refused(tmp_path):
    cache = tmp_path / "cache"
    (cache / "kernels").mkdir(parents=True)
    os.chmod(cache / "kernels", 0o777)
    out = _kernel_in_subprocess(cache)
    assert out.returncode == 0, out.stderr
    assert "refused kernel directory" in out.stdout and "mode 777" in out.stdout
    assert str(cache / "kernels") not in out.stdout.split("|")[0]  # built privately elsewhere


def test_scenario_chosen_cache_is_refused(tmp_path):
    from rampc_cli.config.errors import ScenarioError

    with pytest.raises(ScenarioError, match="RAMPC_CACHE_DIR"):
        load_scenario(str(POLY2), [f"controller.explicit.cache_dir={tmp_path}"])
    chosen = tmp_path / "chosen"
    proc = subprocess.run([sys.executable, "-m", "rampc_cli", "run", str(POLY2), "--out",
                           str(tmp_path / "runs"), "--set", f"controller.explicit.cache_dir={chosen}"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "cache_dir" in proc.stdout + proc.stderr and "RAMPC_CACHE_DIR" in proc.stdout + proc.stderr
    assert not chosen.exists()


def test_a_nan_parameter_is_in_no_region(qp, tmp_path):
    """A NaN measurement must not be located (C: ``!(s <= tol)``; numpy: NaN compares false)."""
    part = build_partition(qp, SETTINGS, cache_dir=tmp_path)
    th = 0.5 * (part.theta_lo + part.theta_hi)
    assert part.evaluate(th, hint=-1)[0] >= 0
    th[1] = np.nan
    assert part.evaluate(th, hint=-1) == (-1, None)
    assert part.locate_batch(th[None])[0] == -1
    from rampc_cli.solvers.explicit.mpqp import Partition

    ref = Partition(part.d, part.nu, part.n_out, part.theta_lo, part.theta_hi, part.A, part.b,
                    part.offsets, part.K, part.k, part.active, part.info, kernel="numpy")
    assert ref.evaluate(th, hint=-1) == (-1, None)
