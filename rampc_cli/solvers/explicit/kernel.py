"""The C point-location kernel of the explicit law: source, private build, verified load.

Region ``r`` holds ``θ`` iff each of its rows ``[a | −b]`` gives ``aᵀθ − b ≤ tol``; the
kernel scans the regions with early exit, trying a hint (the previous region) first, and
evaluates the affine law ``U = K_r θ + k_r`` of the region found (Yang (2021) (4.4)).

Trust (what is loaded into the process): the shared library is compiled with the system C
compiler into ``<cache>/kernels`` — a directory that must be a real directory (not a
symlink), owned by the user and closed to everyone else (mode 0700; it is created so, and a
directory that is not is refused). The SHA-256 of the library is recorded beside it when it
is built, and the library is loaded only when its bytes hash to the recorded value; a file
that does not match (planted, damaged) is rebuilt. Nothing is loaded from a shared temp
folder: when the cache is unusable the library is built in a fresh ``mkdtemp`` directory
(private, unique) for this process only. ``RAMPC_NO_C_KERNEL=1`` (or no compiler) leaves
point location to numpy.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

from rampc_cli.solvers import cachedir
from rampc_cli.solvers.cachedir import default_cache_dir

C_KERNEL = r"""
#include <stddef.h>
/* Region r holds theta iff every row [a | -b] of it gives a.theta - b <= tol (NaN: no). */
static int inside(const double* Ab, const int* off, int r, int d, const double* th, double tol) {
    for (int i = off[r]; i < off[r + 1]; ++i) {
        const double* row = Ab + (size_t)i * (d + 1);
        double s = row[d];
        for (int j = 0; j < d; ++j) s += row[j] * th[j];
        if (!(s <= tol)) return 0;  /* a NaN θ is in no region */
    }
    return 1;
}
int rampc_locate(const double* Ab, const int* off, int R, int d, const double* th,
                 double tol, int hint) {
    if (hint >= 0 && hint < R && inside(Ab, off, hint, d, th, tol)) return hint;
    for (int r = 0; r < R; ++r)
        if (r != hint && inside(Ab, off, r, d, th, tol)) return r;
    return -1;
}
static void law(const double* KK, int r, int nu, int d, int nout, const double* th, double* U) {
    const double* K = KK + (size_t)r * nu * (d + 1);
    for (int i = 0; i < nout; ++i) {
        const double* row = K + (size_t)i * (d + 1);
        double s = row[d];
        for (int j = 0; j < d; ++j) s += row[j] * th[j];
        U[i] = s;
    }
}
int rampc_evaluate(const double* Ab, const int* off, int R, int d, const double* KK, int nu,
                   const double* th, double tol, int hint, double* U) {
    int r = rampc_locate(Ab, off, R, d, th, tol, hint);
    if (r >= 0) law(KK, r, nu, d, nu, th, U);
    return r;
}
/* Separable law: block b reads theta[tidx[j]], writes U[uidx[i]]; ptrs holds per block
   (Ab, off, KK, tidx, uidx), dims (R, d, nu); hints in/out (the region of each block). */
int rampc_evaluate_blocks(int NB, void* const* ptrs, const int* dims, const double* theta,
                          double tol, int* hints, double* U) {
    double th[64];
    for (int b = 0; b < NB; ++b) {
        const double* Ab = (const double*)ptrs[5 * b];
        const int* off = (const int*)ptrs[5 * b + 1];
        const double* KK = (const double*)ptrs[5 * b + 2];
        const int* tidx = (const int*)ptrs[5 * b + 3];
        const int* uidx = (const int*)ptrs[5 * b + 4];
        int R = dims[3 * b], d = dims[3 * b + 1], nu = dims[3 * b + 2];
        if (d > 64) return -2;
        for (int j = 0; j < d; ++j) th[j] = theta[tidx[j]];
        int r = rampc_locate(Ab, off, R, d, th, tol, hints[b]);
        if (r < 0) { hints[b] = -1; return -1; }
        hints[b] = r;
        const double* K = KK + (size_t)r * nu * (d + 1);
        for (int i = 0; i < nu; ++i) {
            const double* row = K + (size_t)i * (d + 1);
            double s = row[d];
            for (int j = 0; j < d; ++j) s += row[j] * th[j];
            U[uidx[i]] = s;
        }
    }
    return 0;
}
void rampc_evaluate_batch(const double* Ab, const int* off, int R, int d, const double* KK,
                          int nu, int nout, const double* TH, int B, double tol,
                          int* regions, double* U) {
    int hint = -1;
    for (int b = 0; b < B; ++b) {
        const double* th = TH + (size_t)b * d;
        int r = rampc_locate(Ab, off, R, d, th, tol, hint);
        regions[b] = r;
        if (r >= 0) { law(KK, r, nu, d, nout, th, U + (size_t)b * nout); hint = r; }
    }
}
"""

TAG = hashlib.sha256(C_KERNEL.encode()).hexdigest()[:16]
_KERNEL = None  # the loaded library; False when unavailable
STATUS = {"kernel": None, "path": None, "note": None}  # how the kernel was obtained (for reports)


# the cache folders' trust rules, shared by every cache (rampc_cli.solvers.cachedir)
UnsafeDirectory, private_dir = cachedir.UnsafeDirectory, cachedir.private_dir


def sha256_file(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _compile(cc: str, out_dir: Path) -> Path:
    """Compile into ``out_dir`` (private) and record the library's hash beside it."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "pointloc.c"
        src.write_text(C_KERNEL)
        so = Path(tmp) / "pointloc.so"
        subprocess.run([cc, "-O3", "-shared", "-fPIC", "-o", str(so), str(src)],
                       check=True, capture_output=True, timeout=60)
        out = out_dir / f"pointloc-{TAG}.so"
        tmp_out = out_dir / f".pointloc-{TAG}.{os.getpid()}.tmp"
        shutil.copyfile(so, tmp_out)
        digest = sha256_file(tmp_out)
        os.replace(tmp_out, out)
        rec = out_dir / f".pointloc-{TAG}.{os.getpid()}.sha"
        rec.write_text(digest + "\n")
        os.replace(rec, out_dir / f"pointloc-{TAG}.sha256")
        return out


def _verified(out_dir: Path) -> Path | None:
    """The library in ``out_dir`` if its bytes hash to the value recorded at build time."""
    so, rec = out_dir / f"pointloc-{TAG}.so", out_dir / f"pointloc-{TAG}.sha256"
    try:
        st = os.lstat(so)
        if stat.S_ISLNK(st.st_mode) or not stat.S_ISREG(st.st_mode):
            return None
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            return None
        return so if sha256_file(so) == rec.read_text().strip() else None
    except OSError:
        return None


def _bind(path: Path):
    lib = ctypes.CDLL(str(path))
    vp, ci, cd = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    lib.rampc_locate.argtypes = [vp, vp, ci, ci, vp, cd, ci]
    lib.rampc_locate.restype = ci
    lib.rampc_evaluate.argtypes = [vp, vp, ci, ci, vp, ci, vp, cd, ci, vp]
    lib.rampc_evaluate.restype = ci
    lib.rampc_evaluate_batch.argtypes = [vp, vp, ci, ci, vp, ci, ci, vp, ci, cd, vp, vp]
    lib.rampc_evaluate_batch.restype = None
    lib.rampc_evaluate_blocks.argtypes = [ci, vp, vp, vp, cd, vp, vp]
    lib.rampc_evaluate_blocks.restype = ci
    return lib


def kernel_path(cache_root: Path) -> Path:
    """Where the verified library lives (building it if needed); raises OSError."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    note = None
    try:
        out_dir = private_dir(Path(cache_root) / "kernels")
        so = _verified(out_dir)
        if so is not None:
            STATUS.update(path=str(so), note="loaded (hash verified)")
            return so
        if cc is None:
            raise OSError("no C compiler")
        so = _compile(cc, out_dir)
        STATUS.update(path=str(so), note="built (hash recorded)")
        return so
    except UnsafeDirectory as exc:
        note = f"refused kernel directory: {exc}"
    except (OSError, subprocess.SubprocessError) as exc:
        if cc is None:
            raise OSError("no C compiler") from exc
        note = f"kernel cache unusable ({exc})"
    if cc is None:
        raise OSError("no C compiler")
    so = _compile(cc, Path(tempfile.mkdtemp(prefix="rampc-kernel-")))  # private, this process only
    STATUS.update(path=str(so), note=f"{note}; built in a private temporary directory")
    return so


def c_kernel(cache_root: Path | None = None):
    """The compiled point-location kernel (built once per cache), or None."""
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL or None
    if os.environ.get("RAMPC_NO_C_KERNEL"):
        _KERNEL = False
        STATUS.update(kernel="numpy", note="RAMPC_NO_C_KERNEL set")
        return None
    if cache_root is None:
        cache_root = default_cache_dir()
    try:
        _KERNEL = _bind(kernel_path(cache_root))
        STATUS["kernel"] = "c"
    except (OSError, subprocess.SubprocessError) as exc:
        _KERNEL = False
        STATUS.update(kernel="numpy", note=str(exc))
    return _KERNEL or None


def reset_kernel() -> None:
    """Forget the loaded kernel (tests; a new cache root)."""
    global _KERNEL
    _KERNEL = None
    STATUS.update(kernel=None, path=None, note=None)
