"""Run directories: ``runs/<scenario name>/<UTC time>-<short id>/``.

Contents: ``scenario.yaml`` (fully resolved, with overrides and seed), ``manifest.json``
(status ``running`` → ``completed`` | ``failed`` | ``interrupted`` | ``aborted_safe``;
``ending``: the status, or ``stop_rule`` for a completed run the plant's stop rule ended;
``t_end`` the simulated time reached, ``duration_planned``; ``hardware`` a hardware
backend's exit report, per servo; times, command line, versions, git commit),
``log.mcap``, ``metrics.json`` and, when Rerun saves, ``recording.rrd``. The manifest is rewritten atomically so a reader never sees half a file;
a run killed with SIGKILL stays ``running`` with a ``pid`` that ``rampc show`` checks.
"""

from __future__ import annotations

import datetime as dt
import functools
import json
import os
import platform
import secrets
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import yaml

PACKAGES = ["rampc", "numpy", "scipy", "casadi", "daqp", "pydantic", "mcap", "rerun-sdk", "PyYAML"]


def utc_now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@functools.lru_cache(maxsize=1)  # once per process: sweep workers run many points
def git_commit() -> str | None:
    """The project's commit (with ``-dirty``) when rampc runs from a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


SYNC = True  # write_json fsyncs (sweep workers turn it off)


class RunDir:
    """One run directory: scenario.yaml, manifest.json, log.mcap, metrics.json, recording.rrd."""

    def __init__(self, path: Path):
        self.path = Path(path)

    @classmethod
    def create(cls, out: Path, name: str) -> RunDir:
        stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        path = Path(out) / name / f"{stamp}-{secrets.token_hex(3)}"
        path.mkdir(parents=True, exist_ok=False)
        return cls(path)

    @classmethod
    def at(cls, path: Path) -> RunDir:
        """A run directory at a fixed path (sweep points); a stale attempt there is replaced."""
        path = Path(path)
        if path.exists():
            shutil.rmtree(path)
        path.mkdir(parents=True)
        return cls(path)

    @property
    def run_id(self) -> str:
        return f"{self.path.parent.name}/{self.path.name}"

    mcap = property(lambda self: self.path / "log.mcap")
    rrd = property(lambda self: self.path / "recording.rrd")
    manifest_path = property(lambda self: self.path / "manifest.json")
    metrics_path = property(lambda self: self.path / "metrics.json")

    def write_scenario(self, resolved: dict) -> None:
        """``scenario.yaml``: the resolved scenario as UTF-8 YAML (Δ stays Δ, not \\u0394)."""
        self.resolved = resolved
        with open(self.path / "scenario.yaml", "w", encoding="utf-8") as f:
            # libyaml's emitter when PyYAML has it: the same text (checked on every shipped
            # scenario), 4× faster, which a sweep of short points notices
            yaml.dump(resolved, f, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper),
                      sort_keys=False, default_flow_style=None, width=100, allow_unicode=True)

    def write_json(self, path: Path, data: dict) -> None:
        """Atomically (a whole file or the old one, whoever reads it); on disk before it is
        renamed (``fsync``) unless :data:`SYNC` is off (sweep workers: the file still
        survives any process's death; a power cut costs the points since the kernel last
        wrote back, which ``--resume`` runs again because their files do not load)."""
        tmp = path.with_suffix(path.suffix + ".tmp")
        text = json.dumps(data, indent=2) + "\n"  # one write: json.dump's ~1 000 small ones
        with open(tmp, "w") as f:  # cost a sweep point 2 ms per manifest
            f.write(text)
            if SYNC:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)

    def read_manifest(self) -> dict:
        return json.loads(self.manifest_path.read_text())

    def start_manifest(self, scenario_name: str, source: str | None, argv: list[str],
                       labels: dict | None = None) -> dict:
        """The first manifest (status ``running``): what ran, where, and the user's ``labels``
        (``name``, ``tags``, ``note``); the setup (plant, controller, backend, seed) comes from
        the scenario written before (:meth:`write_scenario`), for the run index."""
        r = getattr(self, "resolved", None) or {}
        part = lambda key: (r.get(key) or {}).get("type") if isinstance(r.get(key), dict) else None  # noqa: E731
        manifest = {
            "status": "running", "run_id": self.run_id, "scenario": scenario_name,
            "scenario_file": source, "created": utc_now(), "ended": None,
            "command": " ".join(argv or sys.argv), "pid": os.getpid(),
            "host": platform.node(), "versions": dict(versions()), "git_commit": git_commit(),
            "plant": part("plant"), "controller": part("controller"), "backend": part("backend"),
            "seed": r.get("seed"), **(labels or {}),
        }
        self.write_json(self.manifest_path, manifest)
        return manifest
