"""A sweep's points: the seeds and grid parsed from the command line, their product, each
validated before anything runs."""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass

from rampc_cli.config.errors import Problem, ScenarioError

MAX_POINTS = 100_000  # points per sweep (seeds × grid): each is a run directory
MAX_SEED = 2**64 - 1
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


def check_name(name: str) -> None:
    """A sweep name is a directory name under --out, never a path (no separators, no ``..``)."""
    if not NAME.fullmatch(name) or ".." in name:
        raise ScenarioError([Problem(f"--name {name}", 0, 0, "", "a sweep name is a folder name: "
                                     "letters, digits, _ . - (no '/', no '..', at most 100 "
                                     "characters); use --out to choose where it goes")])


def parse_seeds(text: str | None) -> list[int] | None:
    """``0..63`` (inclusive), ``0,3,7`` or a mix ``0..3,10``; at most ``MAX_POINTS`` seeds,
    each below 2⁶⁴."""
    if not text:
        return None
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)\.\.(\d+)", part)
        if m:
            a, b = int(m[1]), int(m[2])
            if b < a:
                raise ValueError(f"--seeds {text}: range {part} is empty")
            if b > MAX_SEED:
                raise ValueError(f"--seeds {text}: seed {b} is not below 2^64")
            if len(seeds) + b - a + 1 > MAX_POINTS:
                raise ValueError(f"--seeds {text}: {len(seeds) + b - a + 1} seeds; a sweep has at "
                                 f"most {MAX_POINTS} points")
            seeds += range(a, b + 1)
        elif part.isdigit() and part.isascii():
            if int(part) > MAX_SEED:
                raise ValueError(f"--seeds {text}: seed {part} is not below 2^64")
            seeds.append(int(part))
        else:
            raise ValueError(f"--seeds {text}: '{part}' is not N or A..B (non-negative integers)")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {text}: a seed is listed twice")
    return seeds


def parse_grid(items) -> list[tuple[str, list[str]]]:
    """``PATH=V1,V2`` → (PATH, [V1, V2]); a value may be a YAML list in brackets."""
    grid = []
    for item in items:
        path, eq, values = item.partition("=")
        if not eq or not path.strip() or not values.strip():
            raise ValueError(f"--grid {item}: expected PATH=V1,V2,... e.g. controller.horizon=1.0,1.5")
        parts, depth, cur = [], 0, ""
        for ch in values:  # split on commas outside brackets: x0=[1,0],[0,1]
            depth += ch in "[{"
            depth -= ch in "]}"
            if ch == "," and depth == 0:
                parts.append(cur.strip())
                cur = ""
            else:
                cur += ch
        parts.append(cur.strip())
        if any(not p for p in parts):
            raise ValueError(f"--grid {item}: empty value")
        if path.strip() in (g[0] for g in grid):
            raise ValueError(f"--grid {item}: {path.strip()} is gridded twice")
        grid.append((path.strip(), parts))
    return grid


@dataclass
class Point:
    index: int
    grid: dict[str, str]  # path -> value text
    seed: int

    @property
    def name(self) -> str:
        return f"p{self.index:04d}"

    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.grid.items()] + [f"seed={self.seed}"]

    @property
    def key(self) -> str:
        """The grid point (without the seed), for aggregation."""
        return ", ".join(f"{k}={v}" for k, v in self.grid.items()) or "(base)"


def make_points(grid, seeds: list[int]) -> list[Point]:
    total = len(seeds)
    for _path, vals in grid:
        total *= len(vals)
    if total > MAX_POINTS:
        raise ScenarioError([Problem("--grid/--seeds", 0, 0, "", f"{total} points (seeds × grid); a "
                                     f"sweep has at most {MAX_POINTS}")])
    combos = itertools.product(*[[(p, v) for v in vals] for p, vals in grid]) if grid else [()]
    points = []
    for combo in combos:
        for seed in seeds:
            points.append(Point(len(points), dict(combo), seed))
    return points


def validate_points(scenario_path: str, sets, duration, points: list[Point]):
    """Validate every distinct grid point once (the seed cannot make a scenario invalid)."""
    from rampc_cli.scenario import load_scenario

    problems, base_name, seen = [], None, set()
    for p in points:
        if p.key in seen:
            continue
        seen.add(p.key)
        try:
            scn = load_scenario(scenario_path, [*sets, *p.overrides()], None, duration)
            base_name = base_name or scn.name
        except ScenarioError as err:
            grid_args = {f"--set {k}={v}" for k, v in p.grid.items()}
            for prob in err.problems:
                path = prob.path.replace("--set ", "--grid ", 1) if prob.path in grid_args else prob.path
                problems.append(Problem(path, prob.line, prob.col, prob.field, prob.message))
    if problems:
        unique = list(dict.fromkeys(problems))
        raise ScenarioError(unique)
    return base_name


