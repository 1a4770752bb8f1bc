"""``rampc figure arm RUN``: the PincherX figures of Yang (2021) §5.3 from a run's MCAP.

- Fig 5.7 (:func:`plot_path`): the gripper's 3-D path in ``base_link`` — dense, from
  ``/truth/segment`` (``x = gripper − target``, so ``p = x + p_ref``), with the positions
  measured at the updates (``/arm/position``), the start, the target (``/arm/target``) and
  the arm's links at the start and the end (``/arm/links``).
- Fig 5.8 (:func:`plot_joints`): the gripper position against the target, and each joint's
  angle (``/arm/joints``: encoders, truth) against its target angle, over time, with the
  goal positions written to the servos (``/arm/command``).

Units come from the log's field table (:mod:`rampc_cli.record.fields`: the descriptions of
the MCAP schemas), the state's from its signal metadata.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rampc_cli.analysis.plotting import axis_label, lay_out, pyplot, units_of

JOINTS = ("waist", "shoulder", "elbow", "wrist")  # /arm/joints order (servo IDs 1–4)
AXES = ("x", "y", "z")


def _unit(topic: str, key: str) -> str:
    from rampc_cli.record.fields import field_entry

    entry = field_entry(topic, key)
    return entry[1] if entry else ""


def arm_data(log) -> dict:
    """The arrays of Figs 5.7–5.8 from a PincherX run log; raises ValueError for a run of
    another plant."""
    if not log.messages.get("/arm/joints"):
        plant = log.scenario.get("plant", {}).get("type", "?")
        raise ValueError(f"the run has no /arm/joints (plant {plant!r}): `figure arm` draws "
                         "PincherX runs (e.g. `rampc run pincherx_reach`)")
    target = np.asarray(log.messages["/arm/target"][0]["points3d"][0], float) \
        if log.messages.get("/arm/target") else np.asarray(log.scenario["plant"]["target"], float)
    t_dense, x_dense = log.trajectory()
    tj, q = log.series("/arm/joints", "q")
    links = log.field("/arm/links", "strip3d")
    return {
        "target": target, "t_dense": t_dense, "p_dense": x_dense + target,
        "t_p": log.series("/arm/position", "p")[0], "p": log.series("/arm/position", "p")[1],
        "t_q": tj, "q": q, "q_true": log.series("/arm/joints", "q_true")[1],
        "q_target": log.series("/arm/joints", "q_target")[1],
        "t_goal": log.series("/arm/command", "q_goal")[0], "q_goal": log.series("/arm/command", "q_goal")[1],
        "links": [np.asarray(links[0], float), np.asarray(links[-1], float)] if links else [],
        "p_unit": units_of(log, "/truth/x", "x", 1)[0] or _unit("/arm/position", "p"),
        "q_unit": _unit("/arm/joints", "q"), "name": log.scenario.get("name", "?"),
        "t_end": float(t_dense[-1]) if len(t_dense) else float(tj[-1]),
    }


def plot_path(log, out: Path) -> Path:
    """Fig 5.7: the gripper's 3-D path with the target."""
    plt = pyplot()
    d = arm_data(log)
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    p, tgt = d["p_dense"], d["target"]
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="C0", lw=1.5, label="gripper path (true, dense)")
    ax.plot(d["p"][:, 0], d["p"][:, 1], d["p"][:, 2], "o", color="C0", ms=3,
            label="gripper at the updates (encoders)")
    ax.plot(*([v] for v in p[0]), "s", color="C2", ms=7, label="start")
    ax.plot(*([v] for v in tgt), "*", color="C3", ms=14, label=f"target {np.round(tgt, 2).tolist()}")
    for links, style, what in zip(d["links"], (":", "-"), ("start", "end")):
        ax.plot(links[:, 0], links[:, 1], links[:, 2], style, color="0.45", lw=2, marker=".",
                label=f"arm at the {what}")
    unit = d["p_unit"]
    ax.set_xlabel(axis_label("x", unit))
    ax.set_ylabel(axis_label("y", unit))
    ax.set_zlabel(axis_label("z", unit))
    pts = np.vstack([p, tgt[None], *d["links"]]) if d["links"] else np.vstack([p, tgt[None]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ax.set_box_aspect(np.maximum(hi - lo, 0.2 * (hi - lo).max()))  # mm are mm on every axis
    handles, labels = ax.get_legend_handles_labels()
    lay_out(fig, f"{d['name']}: the gripper's path in base_link, {d['t_end']:.2f} s "
            "(Yang 2021, Fig 5.7)", handles, labels)
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_joints(log, out: Path) -> Path:
    """Fig 5.8: the gripper position against the target and the joint angles against their
    targets, over time."""
    plt = pyplot()
    d = arm_data(log)
    fig, axes = plt.subplots(7, 1, figsize=(9, 12.5), sharex=True)
    t_end = d["t_end"]
    for i, ax in enumerate(axes[:3]):
        ax.plot(d["t_dense"], d["p_dense"][:, i], "-", color="C0", lw=1.3, label="gripper (true, dense)")
        ax.plot(d["t_p"], d["p"][:, i], "o", color="C0", ms=3, label="gripper at the updates (encoders)")
        ax.axhline(d["target"][i], color="C3", ls="--", lw=1.2, label="target")
        ax.set_ylabel(axis_label(f"p_{AXES[i]}", d["p_unit"]))
    for j, ax in enumerate(axes[3:]):
        ax.plot(d["t_q"], d["q_true"][:, j], "-", color="C1", lw=1.3, label="joint angle (true)")
        ax.plot(d["t_q"], d["q"][:, j], "o", color="C1", ms=3, label="joint angle (encoders)")
        if len(d["t_goal"]):
            ax.step(np.append(d["t_goal"], t_end), np.append(d["q_goal"][:, j], d["q_goal"][-1, j]),
                    where="post", color="0.5", lw=1, label="goal written to the servo")
        ax.step(np.append(d["t_q"], t_end), np.append(d["q_target"][:, j], d["q_target"][-1, j]),
                where="post", color="C3", ls="--", lw=1.2, label="target angle")
        ax.set_ylabel(axis_label(f"q_{JOINTS[j]}", d["q_unit"]))
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    h1, l1 = axes[0].get_legend_handles_labels()
    h2, l2 = axes[3].get_legend_handles_labels()
    keep = [k for k, lab in enumerate(l2) if lab != "target angle"]
    lay_out(fig, f"{d['name']}: gripper position and joint angles against their targets "
            "(Yang 2021, Fig 5.8)", h1 + [h2[k] for k in keep], l1 + [l2[k] for k in keep])
    out = Path(out)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def arm_summary(log) -> str:
    """The reach in numbers: final distance to the target and largest joint error."""
    d = arm_data(log)
    dist = float(np.linalg.norm(d["p_dense"][-1] - d["target"]))
    err = np.abs(d["q_true"][-1] - d["q_target"][-1])
    return (f"gripper {dist:.3g} {d['p_unit']} from the target at t = {d['t_end']:.3g} s; largest "
            f"joint error {err.max():.3g} {d['q_unit']} ({JOINTS[int(err.argmax())]})")
