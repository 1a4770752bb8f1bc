"""Separable mp-QPs: detect independent blocks from the matrices, one partition per block.

The mp-QP of :mod:`rampc_cli.solvers.explicit.mpqp` (cost ``½UᵀHU + θᵀFᵀU``, bounds on ``U``, rows
``c_lo − Sθ ≤ CU ≤ c_hi − Sθ``, box ``Θ``) **decouples** when its variables split into
groups that no matrix links: decision ``U_i`` and ``U_j`` are linked by ``H_ij ≠ 0`` or a
shared row of ``C``; ``U_i`` and parameter ``θ_p`` by ``F_ip ≠ 0`` or a row with
``C_ri ≠ 0`` and ``S_rp ≠ 0``; Θ is a box, so it never links anything. The connected
components of that graph (union–find on the sparsity pattern, nothing about the plant) are
the blocks ``(U_b, θ_b)``; the optimiser is then ``U*(θ) = (U_b*(θ_b))_b``, each block the
small mp-QP of its own sub-matrices, and its critical regions are products of the blocks'
regions (Bemporad et al. 2002: the KKT system is block diagonal). Parameters linked to no
decision (e.g. twolink's angles, which ū does not move when no state bound is imposed) do
not enter the law. ``Y`` (the θθ cost term) does not change the optimiser and is ignored
here; the cost is always evaluated on the whole problem.

PincherX in task space (``x⁺ = x + Tu + Tσ`` with diagonal Q, R, P and per-axis boxes,
Yang (2021) §5.3) gives three blocks with θ_b ∈ R² instead of one θ ∈ R⁶.

:class:`BlockPartition` evaluates the law blockwise; its region id is the mixed-radix
number of the blocks' region ids (−1 when any block has none).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rampc_cli.solvers.explicit.build import BuildSettings, build_partition
from rampc_cli.solvers.explicit.mpqp import ParametricQP, Partition


@dataclass
class Block:
    u: np.ndarray  # indices into U
    p: np.ndarray  # indices into θ
    qp: ParametricQP


def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def _union(parent, i, j):
    a, b = _find(parent, i), _find(parent, j)
    if a != b:
        parent[max(a, b)] = min(a, b)


def split(qp: ParametricQP, tol: float = 0.0) -> list[Block]:
    """The blocks of ``qp`` (one block — the whole problem — when it does not decouple)."""
    nu, d = qp.nu, qp.d
    parent = list(range(nu + d))  # decisions 0..nu-1, parameters nu..nu+d-1
    for i, j in zip(*np.nonzero(np.abs(qp.H) > tol)):
        _union(parent, int(i), int(j))
    for i, p in zip(*np.nonzero(np.abs(qp.F) > tol)):
        _union(parent, int(i), nu + int(p))
    Cz, Sz = np.abs(qp.C) > tol, np.abs(qp.S) > tol
    for r in range(qp.nc):
        nodes = [*np.flatnonzero(Cz[r]), *(nu + np.flatnonzero(Sz[r]))]
        if not np.flatnonzero(Cz[r]).size:
            return [Block(np.arange(nu), np.arange(d), qp)]  # a θ-only row: keep it whole
        for a in nodes[1:]:
            _union(parent, int(nodes[0]), int(a))
    roots: dict[int, tuple[list, list]] = {}
    for i in range(nu):
        roots.setdefault(_find(parent, i), ([], []))[0].append(i)
    for p in range(d):
        root = _find(parent, nu + p)
        if root in roots:
            roots[root][1].append(p)
    if len(roots) <= 1 and sum(len(v[1]) for v in roots.values()) == d:
        return [Block(np.arange(nu), np.arange(d), qp)]
    blocks = []
    for u, p in sorted(roots.values(), key=lambda up: up[0][0]):
        u, p = np.array(u), np.array(p, int)
        rows = np.flatnonzero(Cz[:, u].any(axis=1)) if qp.nc else np.zeros(0, int)
        sub = ParametricQP(qp.H[np.ix_(u, u)], qp.F[np.ix_(u, p)], qp.Y[np.ix_(p, p)],
                           qp.lb[u], qp.ub[u], qp.C[np.ix_(rows, u)], qp.S[np.ix_(rows, p)],
                           qp.c_lo[rows], qp.c_hi[rows], qp.theta_lo[p], qp.theta_hi[p],
                           n_out=len(u))
        blocks.append(Block(u, p, sub))
    return blocks


class BlockPartition:
    """The explicit law of a separable mp-QP: one :class:`Partition` per :class:`Block`.

    Same interface as :class:`Partition` (``evaluate``, ``evaluate_batch``, ``locate_batch``,
    ``n_regions``, ``info``) — ``n_regions`` is the sum over the blocks (what is stored and
    searched), ``info["product_regions"]`` the number of regions of the product partition.
    """

    def __init__(self, qp: ParametricQP, blocks: list[Block], parts: list[Partition], info: dict):
        self.qp, self.blocks, self.parts = qp, blocks, parts
        self.d, self.nu, self.n_out = qp.d, qp.nu, qp.n_out
        self.theta_lo, self.theta_hi = qp.theta_lo, qp.theta_hi
        self.info = info
        self.kernel = parts[0].kernel if parts else "numpy"
        self._U = np.zeros(self.nu)
        self._hints = np.full(len(parts), -1, np.int32)
        self._prepare()

    def _prepare(self) -> None:
        """Mixed radix of the region ids; the one-call C descriptor of all blocks."""
        self._radix = np.cumprod([1] + [max(p.n_regions, 1) for p in self.parts[:-1]])
        self._lib = None
        if self.parts and all(p._lib is not None for p in self.parts) and max(len(b.p) for b in self.blocks) <= 64:
            import ctypes

            self._keep = [(np.ascontiguousarray(b.p, np.int32), np.ascontiguousarray(b.u, np.int32))
                          for b in self.blocks]
            ptrs = []
            for (tidx, uidx), part in zip(self._keep, self.parts):
                ptrs += [part.Ab.ctypes.data, part.offsets.ctypes.data, part.KK.ctypes.data,
                         tidx.ctypes.data, uidx.ctypes.data]
            self._ptrs = np.array(ptrs, np.uintp)
            self._dims = np.array([[p.n_regions, len(b.p), len(b.u)] for b, p in zip(self.blocks, self.parts)],
                                  np.int32).reshape(-1)
            self._theta = np.zeros(self.d)
            vp = ctypes.c_void_p
            self._lib = self.parts[0]._lib
            self._args = (len(self.parts), vp(self._ptrs.ctypes.data), vp(self._dims.ctypes.data),
                          vp(self._theta.ctypes.data), self.parts[0].tol, vp(self._hints.ctypes.data),
                          vp(self._U.ctypes.data))

    @property
    def n_regions(self) -> int:
        return int(sum(p.n_regions for p in self.parts))

    def replace_part(self, b: int, part: Partition) -> None:
        self.parts[b] = part
        self._prepare()

    def evaluate(self, theta, hint: int | None = None):
        """``(region, U)``; ``hint=-1`` starts every block cold, else each block tries the
        region it had at the previous call first."""
        if hint == -1:
            self._hints[:] = -1
        if self._lib is not None:
            self._theta[:] = theta
            if self._lib.rampc_evaluate_blocks(*self._args) != 0:
                return -1, None
            return int(self._hints @ self._radix), self._U.copy()
        theta = np.asarray(theta, float)
        r_tot = 0
        for j, (blk, part) in enumerate(zip(self.blocks, self.parts)):
            r, Ub = part.evaluate(theta[blk.p], hint=-1 if hint == -1 else None)
            if r < 0:
                return -1, None
            self._U[blk.u] = Ub
            r_tot += int(r) * int(self._radix[j])
        return r_tot, self._U.copy()

    def block_regions(self, theta) -> list[int]:
        theta = np.asarray(theta, float)
        return [part.locate(theta[blk.p], hint=part._hint) for blk, part in zip(self.blocks, self.parts)]

    def worst_case_ops(self, n_out: int | None = None) -> dict:
        """Blockwise: each block scans its own regions and evaluates its own entries of the
        first ``n_out`` (default: the applied input ``U[:n_out]``)."""
        n_out = self.n_out if n_out is None else n_out
        ops = [p.worst_case_ops(n_out=int(np.sum(b.u < n_out))) for b, p in zip(self.blocks, self.parts)]
        return {k: int(sum(o[k] for o in ops)) for k in ops[0]}

    def evaluate_batch(self, Theta, n_out: int | None = None):
        Theta = np.ascontiguousarray(Theta, float).reshape(-1, self.d)
        n_out = self.n_out if n_out is None else int(n_out)
        B = Theta.shape[0]
        U = np.full((B, self.nu), np.nan)
        regions = np.zeros(B, np.int64)
        ok = np.ones(B, bool)
        for j, (blk, part) in enumerate(zip(self.blocks, self.parts)):
            r, Ub = part.evaluate_batch(Theta[:, blk.p], n_out=len(blk.u))
            ok &= r >= 0
            U[:, blk.u] = Ub
            regions += np.maximum(r, 0).astype(np.int64) * int(self._radix[j])
        regions[~ok] = -1
        U[~ok] = np.nan
        return regions, U[:, :n_out]

    def locate_batch(self, Theta) -> np.ndarray:
        return self.evaluate_batch(Theta, n_out=1)[0]


def combine_info(parts: list[Partition], blocks: list[Block], d: int, t0: float) -> dict:
    infos = [p.info for p in parts]
    share = float(np.prod([i["feasible_share"] for i in infos]))
    cov = float(np.prod([i["coverage"] for i in infos]))
    n_samples = min(i["samples"] for i in infos)
    free = sorted(set(range(d)) - {int(p) for b in blocks for p in b.p})
    reasons = [f"block {j}: {i['reason']}" for j, i in enumerate(infos) if i.get("reason")]
    return {
        "complete": all(i["complete"] for i in infos), "reason": "; ".join(reasons) or None,
        "n_regions": int(sum(p.n_regions for p in parts)),
        "product_regions": int(np.prod([max(p.n_regions, 1) for p in parts])),
        "blocks": [{"theta": b.p.tolist(), "n_U": len(b.u), "n_regions": p.n_regions,
                    "coverage": p.info["coverage"], "complete": p.info["complete"],
                    "source": p.info.get("source"), "offline_time_s": p.info["offline_time_s"]}
                   for b, p in zip(blocks, parts)],
        "free_parameters": free,
        "offline_time_s": float(sum(i["offline_time_s"] for i in infos)),
        "wall_time_s": time.perf_counter() - t0,
        "feasible_share": share,
        "feasible_share_stderr": float(np.sqrt(max(share * (1 - share), 0.0) / n_samples)),
        "coverage": cov, "samples": n_samples,
        "source": "cache" if all(i.get("source") == "cache" for i in infos) else "computed",
        "load_time_s": float(sum(i.get("load_time_s", 0.0) for i in infos)),
        "cache_warning": "; ".join(i["cache_warning"] for i in infos if i.get("cache_warning")) or None,
    }


def build_explicit(qp: ParametricQP, settings: BuildSettings | None = None, *, separable: bool = True,
                   cache_dir=None, use_cache: bool = True, kernel: str = "auto",
                   progress: bool | None = None):
    """The explicit law of ``qp``: a :class:`BlockPartition` when the matrices decouple
    (and ``separable``), else one :class:`Partition`; each block is cached on its own."""
    t0 = time.perf_counter()
    blocks = split(qp) if separable else [Block(np.arange(qp.nu), np.arange(qp.d), qp)]
    if len(blocks) == 1 and len(blocks[0].p) == qp.d:
        part = build_partition(qp, settings, cache_dir=cache_dir, use_cache=use_cache,
                               kernel=kernel, progress=progress)
        part.info.setdefault("blocks", [{"theta": list(range(qp.d)), "n_U": qp.nu,
                                         "n_regions": part.n_regions,
                                         "coverage": part.info["coverage"],
                                         "complete": part.info["complete"],
                                         "source": part.info.get("source"),
                                         "offline_time_s": part.info["offline_time_s"]}])
        return part
    parts = [build_partition(b.qp, settings, cache_dir=cache_dir, use_cache=use_cache,
                             kernel=kernel, progress=progress) for b in blocks]
    return BlockPartition(qp, blocks, parts, combine_info(parts, blocks, qp.d, t0))
