"""The offline build of an explicit partition (geometric exploration + Monte Carlo gap check).

See :mod:`rampc_cli.solvers.explicit.mpqp` for the regions and the exploration. The per-region cost
is kept low by: Chebyshev LPs in DAQP (C) rather than HiGHS, point location in the C kernel
during the build, and solving the Monte Carlo sample online only where no region holds it
(a point inside a region is feasible by construction, so only the rest needs the QP). None of
these changes what is computed: the regions are the same critical regions (4.4).

:func:`build_partition` reads/writes the disk cache (:mod:`rampc_cli.solvers.explicit.cache`);
an entry that fails its integrity check is rebuilt and ``info["cache_warning"]`` says so.
A progress bar (tqdm, on a terminal only) shows the regions found and the gap-check pass.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rampc_cli.solvers.explicit import cache as mpqp_cache
from rampc_cli.solvers.explicit.mpqp import (
    ALGORITHM_VERSION,
    OnlineQP,
    ParametricQP,
    Partition,
    Region,
    chebyshev,
    critical_region,
)


@dataclass
class BuildSettings:
    max_regions: int = 5000
    time_limit: float = 60.0  # s
    samples: int = 20000  # Monte Carlo points per gap check / feasible-share estimate
    max_gap_passes: int = 10
    seed: int = 0

    def key_fields(self) -> dict:
        return {"samples": self.samples, "seed": self.seed}


def _progress(label: str, enabled: bool | None):
    """A tqdm bar on a terminal (stderr), else None."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(desc=label, unit=" regions", leave=False, file=sys.stderr, dynamic_ncols=True)


def stack_regions(qp: ParametricQP, regions: list[Region], info: dict | None = None,
                  kernel: str = "auto") -> Partition:
    """The :class:`Partition` of a list of regions."""
    if regions:
        A = np.vstack([r.A for r in regions])
        b = np.concatenate([r.b for r in regions])
        offsets = np.concatenate([[0], np.cumsum([len(r.b) for r in regions])])
        K = np.stack([r.K for r in regions])
        k = np.stack([r.k for r in regions])
    else:
        A, b, offsets = np.zeros((0, qp.d)), np.zeros(0), np.zeros(1, int)
        K, k = np.zeros((0, qp.nu, qp.d)), np.zeros((0, qp.nu))
    return Partition(qp.d, qp.nu, qp.n_out, qp.theta_lo, qp.theta_hi, A, b, offsets, K, k,
                     [r.active for r in regions], dict(info or {}), kernel=kernel)


def box_rows(qp: ParametricQP):
    d = qp.d
    return np.vstack([np.eye(d), -np.eye(d)]), np.concatenate([qp.theta_hi, -qp.theta_lo])


def region_at(qp: ParametricQP, theta, active) -> Region | None:
    """The critical region of ``active`` if it is full-dimensional and holds ``θ`` (used by
    the build and by ``grow``: the region of an online solution's active set)."""
    box_A, box_b = box_rows(qp)
    scale = float(np.min(qp.theta_hi - qp.theta_lo)) / 2
    reg = critical_region(qp, active, box_A, box_b, 1e-7 * scale)
    if reg is None or (reg.A @ np.asarray(theta, float) - reg.b).max() > 1e-6 * max(1.0, scale):
        return None
    return reg


@dataclass
class _Builder:
    qp: ParametricQP
    settings: BuildSettings
    progress: bool | None = None
    regions: list = field(default_factory=list)
    known: dict = field(default_factory=dict)

    def __post_init__(self):
        qp = self.qp
        self.lo, self.hi = qp.theta_lo, qp.theta_hi
        self.scale = float(np.min(self.hi - self.lo)) / 2
        self.box_A, self.box_b = box_rows(qp)
        self.r_min = 1e-7 * self.scale
        self.online = OnlineQP(qp)
        self.t0 = time.perf_counter()
        self.reason = None
        self.n_qp = self.n_lp = 0
        self._loc = None
        self.bar = None

    # limits
    def out_of_limits(self) -> bool:
        s = self.settings
        if len(self.regions) >= s.max_regions:
            self.reason = f"region limit {s.max_regions} reached"
        elif time.perf_counter() - self.t0 > s.time_limit:
            self.reason = f"time limit {s.time_limit:g} s reached"
        return self.reason is not None

    def partition(self) -> Partition:
        return stack_regions(self.qp, self.regions)

    def located(self, theta) -> bool:
        if self._loc is None or self._loc.n_regions != len(self.regions):
            self._loc = self.partition()
        return self._loc.locate(theta) >= 0

    def add_from_point(self, theta) -> int | None:
        """Solve at θ and add its critical region; returns its index (None: infeasible/degenerate)."""
        self.n_qp += 1
        res = self.online.solve(theta)
        if not res.success:
            return None
        act = self.online.active_rows(res)
        if act in self.known:
            return self.known[act]
        reg = critical_region(self.qp, act, self.box_A, self.box_b, self.r_min)
        self.n_lp += 1
        if reg is None or (reg.A @ theta - reg.b).max() > 1e-6 * max(1.0, self.scale):
            return None
        self.known[act] = len(self.regions)
        self.regions.append(reg)
        self.queue.append(len(self.regions) - 1)
        if self.bar is not None:
            self.bar.update(1)
        return len(self.regions) - 1

    def explore(self):
        lo, hi = self.lo, self.hi
        while self.queue and not self.out_of_limits():
            reg = self.regions[self.queue.popleft()]
            for i in np.flatnonzero(~reg.is_box):
                if self.out_of_limits():
                    break
                a, beta = reg.A[i], reg.b[i]
                others = np.delete(np.arange(len(reg.b)), i)
                pt, r_f = chebyshev(reg.A[others], reg.b[others], eq=(a, beta), r_max=self.scale)
                self.n_lp += 1
                if pt is None or r_f <= self.r_min:
                    continue
                step = max(1e-8 * self.scale, min(1e-5 * self.scale, 0.1 * r_f))
                s = pt + step * a
                if np.any(s < lo) or np.any(s > hi) or self.located(s):
                    continue
                if self.add_from_point(s) is None:
                    # a degenerate landing point: try a few nearby points on the same side
                    rng = np.random.default_rng(len(self.regions) * 7919 + int(i))
                    for _ in range(3):
                        s2 = pt + step * (2 * a + 0.5 * rng.standard_normal(len(a)))
                        if np.all(s2 >= lo) and np.all(s2 <= hi) and not self.located(s2):
                            if self.add_from_point(s2) is not None:
                                break

    def _solve_feasible(self, thetas) -> np.ndarray:
        self.n_qp += len(thetas)
        return np.array([self.online.solve(t).success for t in thetas], bool)

    def run(self) -> Partition:
        s = self.settings
        self.queue = deque()
        rng = np.random.default_rng(s.seed)
        d = self.qp.d
        sample = rng.uniform(self.lo, self.hi, size=(s.samples, d))
        self.bar = _progress(f"explicit partition (d={d}, {self.qp.nu} decisions)", self.progress)
        try:
            # seed: the centre of Θ, else the first sample points that are feasible
            if self.add_from_point(0.5 * (self.lo + self.hi)) is None:
                for th in sample[:200]:
                    if self.add_from_point(th) is not None:
                        break
            known_feasible = np.zeros(s.samples, bool)  # found feasible by an online solve
            known_infeasible = np.zeros(s.samples, bool)
            passes = 0
            while not self.out_of_limits():
                self.explore()
                if self.reason is not None:
                    break
                covered = self.partition().locate_batch(sample) >= 0
                todo = np.flatnonzero(~covered & ~known_feasible & ~known_infeasible)
                feas = self._solve_feasible(sample[todo])
                known_feasible[todo[feas]] = True
                known_infeasible[todo[~feas]] = True
                gaps = np.flatnonzero(known_feasible & ~covered)
                if not len(gaps) or passes >= s.max_gap_passes:
                    break
                passes += 1
                if self.bar is not None:
                    self.bar.set_postfix_str(f"gap check pass {passes}: {len(gaps)} uncovered")
                for j in gaps:
                    if self.located(sample[j]):
                        continue
                    self.add_from_point(sample[j])
                    if self.out_of_limits():
                        break
        finally:
            if self.bar is not None:
                self.bar.close()
        part = self.partition()
        covered = part.locate_batch(sample) >= 0
        if self.reason is not None:  # stopped early: classify what the loop did not reach
            todo = np.flatnonzero(~covered & ~known_feasible & ~known_infeasible)
            feas = self._solve_feasible(sample[todo])
            known_feasible[todo[feas]] = True
        feasible = covered | known_feasible
        n_cov, n_feas = int(covered.sum()), int(feasible.sum())
        share = n_feas / s.samples
        complete = self.reason is None and n_cov == n_feas
        if self.reason is None and n_cov < n_feas:
            self.reason = f"{n_feas - n_cov} feasible sample(s) still uncovered after {passes} gap passes"
        part.info = {
            "complete": complete, "reason": self.reason, "n_regions": part.n_regions,
            "offline_time_s": time.perf_counter() - self.t0,
            "feasible_share": share,
            "feasible_share_stderr": float(np.sqrt(max(share * (1 - share), 0.0) / s.samples)),
            "coverage": n_cov / n_feas if n_feas else 0.0,
            "samples": s.samples, "gap_passes": passes, "qp_solves": self.n_qp,
            "lp_solves": self.n_lp, "max_regions": s.max_regions, "time_limit": s.time_limit,
            "algorithm": ALGORITHM_VERSION, "d": self.qp.d, "n_U": self.qp.nu,
            "n_constraints": self.qp.q,
        }
        return part


def cache_path(qp: ParametricQP, settings: BuildSettings, cache_dir=None) -> tuple[Path, str]:
    key = qp.key(**settings.key_fields())
    root = Path(cache_dir).expanduser() if cache_dir else mpqp_cache.default_cache_dir()
    return root / "mpqp" / f"{key[:24]}.npz", key


def build_partition(qp: ParametricQP, settings: BuildSettings | None = None, *,
                    cache_dir: Path | str | None = None, use_cache: bool = True,
                    kernel: str = "auto", progress: bool | None = None) -> Partition:
    """The explicit solution of ``qp`` over its box: from the disk cache when there, else built
    (and then cached). ``info["source"]`` says which ("cache" | "computed"); a rejected cache
    entry is rebuilt and ``info["cache_warning"]`` says why. ``cache_dir`` is for callers
    that the user controls (tests, the CLI); scenarios cannot set it."""
    settings = settings or BuildSettings()
    path, key = cache_path(qp, settings, cache_dir)
    warning = None
    if use_cache:  # the cache folders' trust rules (rampc_cli.solvers.cachedir)
        try:
            mpqp_cache.cachedir.private_dir(path.parent, tighten=True)
        except mpqp_cache.cachedir.UnsafeDirectory as exc:
            warning, use_cache = f"partition cache not used: {exc}", False
        except OSError:
            pass  # cannot be made: saving says so below
    if use_cache and os.path.lexists(path):  # a link or FIFO there is checked, not followed
        t0 = time.perf_counter()
        try:
            part = mpqp_cache.load(path, kernel=kernel, expect=qp)
            ok = part.info.get("complete") or (
                settings.max_regions <= part.info.get("max_regions", 0)
                and settings.time_limit <= part.info.get("time_limit", 0.0))
            if ok:
                part.info.update(source="cache", cache_path=str(path), key=key,
                                 load_time_s=time.perf_counter() - t0)
                return part
        except mpqp_cache.CacheRejected as exc:
            warning = f"cache entry {path} rejected ({exc}); rebuilt"
        except OSError as exc:
            warning = f"cache entry {path} unreadable ({exc}); rebuilt"
    part = _Builder(qp, settings, progress=progress).run()
    part.info.update(key=key)
    if use_cache:
        try:
            part.info["cache_path"] = str(path)
            mpqp_cache.save(part, path)
        except OSError as exc:
            part.info.pop("cache_path")
            part.info["cache_error"] = str(exc)
    if warning:
        part.info["cache_warning"] = warning
    part.info["source"] = "computed"
    return Partition(part.d, part.nu, part.n_out, part.theta_lo, part.theta_hi, part.A, part.b,
                     part.offsets, part.K, part.k, part.active, part.info, kernel=kernel)


def grow(part: Partition, qp: ParametricQP, theta, online: OnlineQP):
    """Partial enumeration (Pannocchia, Rawlings, Wright 2007): solve at ``θ`` online and, when
    its active set gives a full-dimensional critical region holding ``θ``, return
    ``(partition with that region, online result)``; ``(part, result)`` when no region could
    be formed (degenerate), ``(part, None)`` when infeasible. The grown partition is written
    back to the cache entry it came from (``info["cache_path"]``)."""
    res = online.solve(theta)
    if not res.success:
        return part, None
    reg = region_at(qp, theta, online.active_rows(res))
    if reg is None:
        return part, res
    new = part.with_region(reg)
    new.info = {**part.info, "n_regions": new.n_regions, "grown": part.info.get("grown", 0) + 1}
    if new.info.get("cache_path"):
        try:
            mpqp_cache.save(new, Path(new.info["cache_path"]))
        except OSError as exc:
            new.info["cache_error"] = str(exc)
    return new, res
