"""The explicit law as dependency-free C99 (what an embedded user of explicit MPC takes away).

:func:`write_c` writes ``<name>.h``, ``<name>.c`` and ``README.md`` for a
:class:`~rampc_cli.solvers.explicit.mpqp.Partition` or a separable
:class:`~rampc_cli.solvers.explicit.blocks.BlockPartition`: per block its regions' rows
``[a | −b]`` (θ in region r iff aᵀθ − b ≤ tol on every row, Yang (2021) (4.4)), the affine law
of the first move ``u = K_r θ + k_r`` (``U[:n_out]``, the applied input), and the indices of
θ and u it reads and writes. ``<name>_evaluate(theta, u, hint)`` locates θ block by block —
the region in ``hint[b]`` (the previous step's) first, then a linear scan — and writes u;
it returns 0, or −1 when some block has no region at θ (infeasible, or outside the
parameter box / the explored part). No allocation, no libm, no globals written.
Numbers are printed with 17 significant digits, so the C law equals the Python one bit for
bit up to the order of the additions.
"""

from __future__ import annotations

import re
from pathlib import Path
from string import Template

import numpy as np


def _blocks(part):
    """``(theta_idx, u_idx, Partition, rows of K for those u)`` per block."""
    n_out = part.n_out
    if hasattr(part, "blocks"):
        out = []
        for blk, sub in zip(part.blocks, part.parts):
            sel = np.flatnonzero(blk.u < n_out)
            out.append((blk.p, blk.u[sel], sub, sel))
        return out
    return [(np.arange(part.d), np.arange(n_out), part, np.arange(n_out))]


def _num(x) -> str:
    return repr(float(x)) if np.isfinite(x) else "0.0"


def _array(ctype: str, name: str, values, per_line: int = 6) -> str:
    vals = [(_num(v) if ctype == "double" else str(int(v))) for v in np.ravel(values)]
    if not vals:
        vals = ["0"]
    lines = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return f"static const {ctype} {name}[{len(vals)}] = {{\n    " + ",\n    ".join(lines) + "\n};\n"


def write_c(part, out_dir: Path, name: str = "rampc_law", source: str = "", tol: float = 1e-9) -> list[Path]:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ValueError(f"--name must be a C identifier (got {name!r})")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    blocks = _blocks(part)
    d, n_out, NB = part.d, part.n_out, len(blocks)
    up = name.upper()
    body = [f"/* {name}.c — explicit MPC law exported by rampc{(' from ' + source) if source else ''}.\n"
            f"   C99, no dependencies. See README.md. */\n", f'#include "{name}.h"\n\n']
    max_d = max(len(t) for t, _, _, _ in blocks)
    total_rows = 0
    for j, (tidx, uidx, sub, sel) in enumerate(blocks):
        rows = np.hstack([sub.A, -sub.b[:, None]]) if sub.n_regions else np.zeros((0, len(tidx) + 1))
        law = np.concatenate([sub.K[:, sel, :], sub.k[:, sel, None]], axis=2) if sub.n_regions else np.zeros(0)
        total_rows += rows.shape[0]
        body.append(_array("double", f"B{j}_ROWS", rows, len(tidx) + 1))
        body.append(_array("int", f"B{j}_OFF", sub.offsets, 12))
        body.append(_array("double", f"B{j}_LAW", law, len(tidx) + 1))
        body.append(_array("int", f"B{j}_THETA", tidx, 12))
        body.append(_array("int", f"B{j}_U", uidx, 12))
    body.append(Template("""
typedef struct {
    int d, R, n_u;
    const int* theta;   /* indices into theta */
    const int* u;       /* indices into u */
    const double* rows; /* (rows, d+1): a, -b */
    const int* off;     /* (R+1): first row of each region */
    const double* law;  /* (R, n_u, d+1): K, k */
} block_t;

static const block_t BLOCKS[${NB}] = {
${blocks}
};

static int inside(const block_t* B, int r, const double* th) {
    for (int i = B->off[r]; i < B->off[r + 1]; ++i) {
        const double* row = B->rows + (long)i * (B->d + 1);
        double s = row[B->d];
        for (int j = 0; j < B->d; ++j) s += row[j] * th[j];
        if (!(s <= ${tol})) return 0;  /* NaN never inside */
    }
    return 1;
}

static int locate(const block_t* B, const double* th, int hint) {
    if (hint >= 0 && hint < B->R && inside(B, hint, th)) return hint;
    for (int r = 0; r < B->R; ++r)
        if (r != hint && inside(B, r, th)) return r;
    return -1;
}

int ${name}_evaluate(const double* theta, double* u, int* hint) {
    double th[${max_d}];
    for (int b = 0; b < ${NB}; ++b) {
        const block_t* B = &BLOCKS[b];
        for (int j = 0; j < B->d; ++j) th[j] = theta[B->theta[j]];
        int r = locate(B, th, hint ? hint[b] : -1);
        if (r < 0) return -1;
        if (hint) hint[b] = r;
        const double* K = B->law + (long)r * B->n_u * (B->d + 1);
        for (int i = 0; i < B->n_u; ++i) {
            const double* row = K + (long)i * (B->d + 1);
            double s = row[B->d];
            for (int j = 0; j < B->d; ++j) s += row[j] * th[j];
            u[B->u[i]] = s;
        }
    }
    return 0;
}

int ${name}_n_theta(void) { return ${UP}_N_THETA; }
int ${name}_n_u(void) { return ${UP}_N_U; }
int ${name}_n_blocks(void) { return ${UP}_N_BLOCKS; }
""").substitute({"NB": NB, "max_d": max_d, "name": name, "UP": up, "tol": repr(float(tol)),
       "blocks": ",\n".join(f"    {{{len(t)}, {sub.n_regions}, {len(u)}, B{j}_THETA, B{j}_U, B{j}_ROWS, "
                            f"B{j}_OFF, B{j}_LAW}}" for j, (t, u, sub, _) in enumerate(blocks))}))
    ops = part.worst_case_ops()
    header = f"""/* {name}.h — explicit MPC law exported by rampc. C99, no dependencies. */
#ifndef {up}_H
#define {up}_H

#define {up}_N_THETA {d}   /* parameter θ = (x_k, σ_k) */
#define {up}_N_U {n_out}       /* first move u = U[0:{n_out}] */
#define {up}_N_BLOCKS {NB}  /* independent blocks (hint has one entry each) */

/* u = the optimal first move at theta. hint: {NB} ints, the previous regions (start
   with -1; updated in place; NULL for none). Returns 0, or -1 if no region holds theta
   (infeasible or outside the explored parameter set): u is then not written in full. */
int {name}_evaluate(const double* theta, double* u, int* hint);
int {name}_n_theta(void);
int {name}_n_u(void);
int {name}_n_blocks(void);

#endif
"""
    per_block = "\n".join(
        f"| {j} | θ{list(map(int, t))} | u{list(map(int, u))} | {sub.n_regions} | "
        f"{int(sub.offsets[-1])} | {sub.worst_case_ops(n_out=len(u))['multiply_adds']} |"
        for j, (t, u, sub, _) in enumerate(blocks))
    info = part.info
    readme = f"""# {name}: an explicit MPC law in C99

Exported by `rampc export{(' ' + source) if source else ''}`. Files: `{name}.h`, `{name}.c` (no dependencies,
no allocation, no libm). Build: `cc -std=c99 -O2 -c {name}.c`.

```c
#include "{name}.h"
double theta[{up}_N_THETA];   /* θ = (x_k, σ_k): the measured state and the estimate σ_k */
double u[{up}_N_U];
int hint[{up}_N_BLOCKS] = {{{', '.join(['-1'] * NB)}}};
if ({name}_evaluate(theta, u, hint) != 0) {{ /* no region: infeasible or unexplored, use a fallback */ }}
```

The law: the critical regions of the mp-QP (Yang 2021 (4.3)–(4.4)); in region r the first
move is `u = K_r θ + k_r`. θ belongs to region r when every row `a·θ − b ≤ {tol:g}`.
Each block is located on its own (separable problem: {NB} block(s)); the region in `hint`
is tried first (the previous step's), then all regions in order.

| block | reads | writes | regions | rows | worst-case multiply-adds |
|---|---|---|---|---|---|
{per_block}

Worst case per call (θ in the last region scanned of every block): {ops['multiply_adds']}
multiply-adds and {ops['comparisons']} comparisons ({ops['rows']} rows). With a good hint
(θ in the previous region) it is one region's rows per block.

Partition: complete = {bool(info.get('complete'))}, coverage of the feasible parameters
{info.get('coverage', 0):.4f} (Monte Carlo, {info.get('samples')} samples), feasible share of the
parameter box {info.get('feasible_share', 0):.3f}. Parameter box: lower {np.round(part.theta_lo, 6).tolist()},
upper {np.round(part.theta_hi, 6).tolist()}.
"""
    paths = [out_dir / f"{name}.h", out_dir / f"{name}.c", out_dir / "README.md"]
    paths[0].write_text(header)
    paths[1].write_text("".join(body))
    paths[2].write_text(readme)
    return paths
