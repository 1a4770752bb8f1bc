"""Foxglove's well-known schemas beside rampc's own channels, so its Log and 3D panels show a run.

The MCAP sink passes every message through :class:`FoxgloveView`, which answers the
messages Foxglove has a schema for (JSON encoding, the schemas of the npm package
``@foxglove/schemas`` 2.1.0, shipped in ``foxglove_schemas/``, MIT licence: see its
``NOTICE``):

- ``/controller/event`` → ``/foxglove/log`` (``foxglove.Log``: level info 2, warning 3,
  error 4, name ``rampc``);
- a ``frames`` message (``/arm/frames``: ``parent``, ``child``, ``translation`` mm,
  ``rotation`` quaternions) → ``/foxglove/tf`` (``foxglove.FrameTransforms``, metres);
- the 3-D fields of the Rerun sink (``strip3d``, ``points3d``, ``path3d``) →
  ``/foxglove/scene`` (``foxglove.SceneUpdate``), in frame ``base_link``: a ``strip3d`` or
  ``points3d`` topic is one entity (the topic its id) replaced by each message; a ``path3d``
  trail adds one entity a message, ``<topic>#k``, the segment from point k − 1 to point k
  (kept: lifetime 0), so the path so far is drawn and the log grows linearly.

Lengths in ``mm`` (the field catalogue's unit) are written in metres, Foxglove's unit.
Readers of the run (:func:`rampc_cli.record.mcap_read.read_mcap`) skip these channels:
they are a view of the others.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

SCHEMAS = Path(__file__).with_name("foxglove_schemas")
PREFIX = "/foxglove/"
LOG, TF, SCENE = "/foxglove/log", "/foxglove/tf", "/foxglove/scene"
SCHEMA_OF = {LOG: "foxglove.Log", TF: "foxglove.FrameTransforms", SCENE: "foxglove.SceneUpdate"}
LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
ROOT_FRAME = "base_link"
_COLOUR = {"strip3d": (0.12, 0.47, 0.71), "points3d": (0.84, 0.15, 0.16), "path3d": (1.0, 0.5, 0.05)}


def schema_data(name: str) -> bytes:
    """The published JSON Schema of ``name`` (``foxglove.Log``, …) as shipped, byte for byte."""
    return (SCHEMAS / f"{name}.json").read_bytes()


def _time(t: float) -> dict:
    ns = max(0, int(round(t * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _scale(topic: str, key: str) -> float:
    from rampc_cli.record.fields import field_entry

    entry = field_entry(topic, key)
    return 1e-3 if entry is not None and entry[1] == "mm" else 1.0


def _point(p, s: float) -> dict:
    return {"x": float(p[0]) * s, "y": float(p[1]) * s, "z": float(p[2]) * s}


_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _line(points: list[dict], rgb) -> dict:
    return {"type": 0, "pose": _POSE, "thickness": 3.0, "scale_invariant": True, "points": points,
            "color": {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": 1.0}, "colors": [], "indices": []}


def _sphere(p: dict, rgb, size: float) -> dict:
    return {"pose": {"position": p, "orientation": _POSE["orientation"]},
            "size": {"x": size, "y": size, "z": size},
            "color": {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": 1.0}}


def _entity(topic: str, t: float, lines=(), spheres=()) -> dict:
    return {"timestamp": _time(t), "frame_id": ROOT_FRAME, "id": topic, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": list(spheres),
            "cylinders": [], "lines": list(lines), "triangles": [], "texts": [], "models": []}


def log_message(t: float, msg: dict) -> dict:
    """``foxglove.Log`` of a ``/controller/event``."""
    return {"timestamp": _time(t), "level": LEVEL.get(str(msg.get("level")), 0),
            "message": str(msg.get("message", "")), "name": "rampc", "file": "", "line": 0}


def frame_transforms(topic: str, t: float, msg: dict) -> dict:
    """``foxglove.FrameTransforms`` of a ``frames`` message (translations in metres)."""
    s = _scale(topic, "translation")
    stamp = _time(t)
    return {"transforms": [
        {"timestamp": stamp, "parent_frame_id": str(p), "child_frame_id": str(c),
         "translation": _point(tr, s), "rotation": dict(zip("xyzw", (float(v) for v in r)))}
        for p, c, tr, r in zip(msg["parent"], msg["child"], msg["translation"], msg["rotation"])]}


class FoxgloveView:
    """The Foxglove messages answering one rampc message (it keeps each ``path3d`` trail's last point)."""

    def __init__(self):
        self._trails: dict[str, tuple[int, list[dict]]] = {}  # topic -> (k, [point k])

    @staticmethod
    def wants(topic: str) -> bool:
        """Whether :meth:`translate` may answer ``topic`` (the logger decodes only those)."""
        return topic == "/controller/event" or topic.startswith("/arm/")

    def translate(self, topic: str, t: float, msg: dict[str, Any]) -> list[tuple[str, dict]]:
        """``[(foxglove topic, message), …]`` for ``msg`` published on ``topic`` at ``t``."""
        if topic == "/controller/event":
            return [(LOG, log_message(t, msg))]
        if {"parent", "child", "translation", "rotation"} <= msg.keys():
            return [(TF, frame_transforms(topic, t, msg))]
        out = []
        for key in ("strip3d", "points3d", "path3d"):
            if key not in msg:
                continue
            s, rgb = _scale(topic, key), _COLOUR[key]
            if key == "path3d":  # one segment a message (the log grows linearly, not as n²)
                k, last = self._trails.get(topic, (-1, []))
                now = _point(msg[key], s)
                ent = _entity(f"{topic}#{k + 1}", t, lines=[_line([*last, now], rgb)])
                self._trails[topic] = (k + 1, [now])
            elif key == "strip3d":
                value = msg[key]
                nested = len(value) and len(value[0]) and hasattr(value[0][0], "__len__")
                strips = value if nested else [value]
                pts = [[_point(p, s) for p in strip] for strip in strips]
                joints = [_sphere(p, rgb, 0.012) for strip in pts for p in strip]
                ent = _entity(topic, t, lines=[_line(p, rgb) for p in pts], spheres=joints)
            else:
                ent = _entity(topic, t, spheres=[_sphere(_point(p, s), rgb, 0.02) for p in msg[key]])
            out.append((SCENE, {"deletions": [], "entities": [ent]}))
        return out
