"""What every logged field means, with its unit: the ``description`` of each field of each
channel's JSON Schema (Foxglove shows it; ``rampc export-data`` keeps it).

The plant's own signals (``/plant/y``, ``/truth/x``, …) are described from the run's signal
metadata (names and units of the plant); everything else is described here, once. A unit
``@x`` is the plant's state units, ``@u`` its input units (resolved per run); ``1`` marks a
dimensionless number. ``/monitor/<name>`` topics share one entry (``/monitor/*``).
"""

from __future__ import annotations

S, ONE, X, U, MM, RAD = "s", "1", "@x", "@u", "mm", "rad"
W = "@x/s"  # a disturbance or a rate of the state (Δ enters ẋ)

FIELDS: dict[str, dict[str, tuple[str, str]]] = {
    "/truth/segment": {"x": ("the true state on the time grid t of the held interval (dense truth)", X)},
    "/controller/prediction": {
        "x": ("the predicted states x̂ at the nodes t of the update's plan", X),
        "u": ("the planned inputs, held over each node interval (N of them on N + 1 nodes)", U)},
    "/controller/status": {
        "status": ("the solver's own status text", ""), "success": ("the solve succeeded", ""),
        "iterations": ("solver iterations of the update", ONE),
        "path": ("what produced u (interfaces.SolvePath): qp, nlp, sqp, ipopt_rescue, explicit, online, soft, "
                 "shifted_fallback, unsolved_clipped, terminal_law", ""),
        "region": ("EAMPC: the explicit law's region holding θ was known, grown or none", ""),
        "relaxed": ("the constraints were relaxed (softened) in this update", ""),
        "slack": ("the largest slack of the softened constraints", X)},
    "/controller/event": {"level": ("info, warning or error", ""), "message": ("what happened", "")},
    "/controller/explicit_law": {
        "blocks": ("independent blocks of the separable partition", ONE),
        "complete": ("every feasible parameter is covered by a region", ""),
        "coverage": ("share of the feasible parameter box covered (Monte Carlo)", ONE),
        "n_regions": ("critical regions of the explicit law", ONE),
        "reason": ("why the law is incomplete, if it is", ""), "source": ("built or loaded from the cache", ""),
        "summary": ("the law in one line", "")},
    "/controller/region": {"region": ("the explicit law's region holding θ (−1: not explicit)", ONE)},
    "/controller/minmax": {
        "scenarios": ("disturbance scenarios in the min-max QP of the update", ONE),
        "solves": ("QP solves of the cutting-plane loop", ONE),
        "cost_nominal": ("cost of the plan under the nominal disturbance", ""),
        "cost_scenario_max": ("largest cost over the scenarios in the problem", ""),
        "cost_worst_found": ("largest cost found over the outer sets (a lower estimate of the max)", ""),
        "violation": ("largest violation of the softened node constraints (0: hard constraints hold)", X)},
    "/controller/multistage": {
        "x_branches": ("the predicted state of each branch of the scenario tree", X),
        "slack": ("the largest slack of the softened branch constraints", X)},
    "/controller/tube": {"z0": ("the nominal initial state z_k chosen by the tube MPC", X),
                         "slack": ("the largest slack of the softened tightened constraints", X)},
    "/controller/tube_sets": {
        "K": ("the tube's ancillary feedback gain, u = v + K(x − z)", "@u per @x"),
        "alpha": ("the scaling α of the RPI approximation Z = (1 − α)⁻¹ ⊕ A_K^i W", ONE),
        "s": ("terms of the Minkowski sum of the RPI approximation", ONE),
        "empty": ("the tightened constraint set is empty", ""),
        "epsilon": ("the RPI approximation's accuracy ε", X),
        "generators": ("generators of the zonotope Z", X),
        "theta": ("θ, the radius of Ω = B(θ) (2.6)", W), "w_box": ("half-widths of the one-period set W̄", X),
        "x_lo": ("lower bounds of X ⊖ Z", X), "x_hi": ("upper bounds of X ⊖ Z", X),
        "u_lo": ("lower bounds of U ⊖ KZ", U), "u_hi": ("upper bounds of U ⊖ KZ", U),
        "z_half_widths": ("half-widths of the box around Z", X), "kz_half_widths": ("half-widths of the box around KZ", U),
        "terminal_H": ("rows H of the terminal set O_∞ = {z : H z ≤ h} (maximal positively invariant under A + BK inside X ⊖ Z, KZ-tightened U)", "1/@x"),
        "terminal_h": ("right-hand sides h of the terminal set O_∞ = {z : H z ≤ h}", ONE)},
    "/controller/uncertainty": {
        "centre": ("centres of the predicted sets W_k(t) at the plan's nodes t (2.15)–(2.16)", W),
        "radius": ("radii of the outer balls of W_k(t)", W),
        "what_centre": ("centres of the estimate's sets Ŵ_k(t)", W), "what_radius": ("radii of Ŵ_k(t)", W),
        "xk_norm": ("‖x_k‖ of the measured state the sets start from", X),
        "theta": ("θ, the radius of Ω = B(θ) (2.6)", W)},
    "/controller/bounds": {
        "theta": ("θ = l_Δ X̄ + b_Δ, the radius of Ω (2.6)", W), "r": ("r of (2.11)", W),
        "gamma": ("γ(T_s) = 2rT_s + (1 − e^{−aT_s})θ, the estimation error bound (2.11)", W),
        "xi": ("ξ = l_u Ū + b_Δ (2.11)", W), "upsilon": ("Υ(T_s) of the estimator (2.8)", ONE),
        "a": ("the estimator gain a (2.8)", "1/s"), "T_s": ("the estimator's sampling period", S),
        "l_x": ("Lipschitz constant l_x of f in x (2.3)", "1/s"), "l_u": ("Lipschitz constant l_u of f in u (2.3)", "@x/(@u s)"),
        "l_delta": ("l_Δ, Lipschitz constant of Δ in x (2.4)", "1/s"), "l_t": ("l_t, Lipschitz constant of Δ in t (2.4)", "@x/s²"),
        "b_delta": ("b_Δ ≥ ‖Δ(t, 0)‖ (2.5)", W), "l_delta_t": ("l_Δt of (2.5)", "@x/s³"),
        "b_delta_t": ("b_Δt of (2.5)", "@x/s²"), "l_delta_x": ("l_Δx of (2.5)", "1/s"), "b_delta_x": ("b_Δx of (2.5)", "1/s"),
        "X_bar": ("X̄ = max_X ‖x‖", X), "U_bar": ("Ū = max_U ‖u‖", U), "F_bar": ("F̄ = max_{X×U} ‖f‖", W),
        "F_bar_exact": ("F̄ is exact (analytic or certified), not sampled", "")},
    "/estimator/sigma": {"sigma": ("σ_k, the EAMPC estimate of f(x_k) (4.11)–(4.12)", W)},
    "/estimator/epsilon": {"epsilon": ("ε_k = x̂_k − x_k, the estimator's error (4.11)", X)},
    "/estimator/x_hat": {"x_hat": ("x̂_{k+1}, the estimator's predicted state (4.11)", X)},
    "/estimator/sigma_hat": {"sigma_hat": ("σ̂, the AMPC estimate of Δ (2.8)–(2.9)", W)},
    "/estimator/x_tilde": {"x_tilde": ("x̃ = x̂ − x, the AMPC estimator's error (2.8)", X)},
    "/estimator/gamma": {"gamma": ("γ(T_s), the bound on ‖Δ − σ̂‖ (2.11)", W), "upsilon": ("Υ(T_s) (2.8)", ONE)},
    "/lampc/interval": {"dt0": ("Δt_0*, the self-triggered sampling interval to the next update (3.14)", S),
                        "epsilon_k": ("ε_k, the back-off of the update (Lemma 1)", X)},
    "/lampc/steps": {"dt": ("the LAM step lengths Δt_i of the plan (3.14)", S)},
    "/lampc/horizon": {"T": ("T_k = Σ Δt_i, the plan's (varying) horizon", S)},
    "/lampc/value": {"V": ("the optimal cost of the FHOCP (smoothed)", ""), "V_exact": ("the same with the exact norm", "")},
    "/lampc/warm_start": {"violation": ("largest constraint violation of the shifted warm start", X)},
    "/lampc/tightening": {
        "epsilon": ("ε used in (3.12)", X), "L_s": ("L_s used in (3.12) (3.7)", ONE), "L_f": ("L_f (3.13)", "1/s"),
        "radii": ("r_0..r_N, the back-offs of (3.12)", X), "source": ("theory, given or none", ""),
        "theory_epsilon": ("ε from its definition, sampled", X), "theory_L_s": ("L_s from its definition, sampled", ONE),
        "dt_min": ("the floor log(1 + δ)/L_f of the sampling interval (3.14)", S)},
    "/arm/joints": {"q": ("joint angles from the encoders (waist, shoulder, elbow, wrist)", RAD),
                    "q_true": ("true joint angles (simulation)", RAD), "q_target": ("joint angles of the target pose", RAD)},
    "/arm/command": {"q_goal": ("goal positions written to the servos", RAD),
                     "qdot": ("joint velocities of the velocity-IK step", "rad/s")},
    "/arm/position": {"p": ("gripper position from the measured joints (x, y, z)", MM)},
    "/arm/ik": {"residual": ("task-space residual of the IK step", "mm/s"),
                "sigma_min": ("smallest singular value of the Jacobian", "mm/rad"),
                "damping": ("damping λ of the damped least squares", "mm/rad"),
                "singular": ("the Jacobian is near singular", ""), "limited": ("a joint limit or speed limit clipped the step", "")},
    "/arm/links": {"strip3d": ("the arm's links as a 3-D line strip, base to gripper (x, y, z)", MM)},
    "/arm/frames": {"parent": ("the parent frame of each link frame (URDF names)", ""),
                    "child": ("the link frame placed in its parent (URDF names)", ""),
                    "translation": ("the child frame's origin in its parent (x, y, z)", MM),
                    "rotation": ("the child frame's orientation in its parent, quaternion (x, y, z, w)", ONE)},
    "/arm/gripper": {"path3d": ("the gripper's path so far (x, y, z)", MM)},
    "/arm/target": {"points3d": ("the target position (x, y, z)", MM)},
    "/hardware/timing": {"latency": ("read start to goal write of the cycle", S), "read": ("the sync read of the servos", S),
                         "compute": ("read end to the next write (controller and logging)", S),
                         "write": ("the sync write of the goals", S), "wake": ("lateness of the wake-up past the deadline", S),
                         "deadline_miss": ("the cycle missed its deadline", "")},
    "/hardware/safe_stop": {"ids": ("the servo ids checked", ""), "torque": ("torque enable read back per servo (−1: unknown)", ""),
                            "hw_error": ("hardware error status per servo", ""), "result": ("the check's result per servo", ""),
                            "safe": ("every servo confirmed torque off", ""), "message": ("what the check found", "")},
    "/hardware/fault": {"message": ("the hardware fault that ended the run", "")},
    "/monitor/*": {"value": ("the monitored quantity (in the units of its bound)", ""),
                   "bound": ("the theory's bound on it (0: any positive value is a violation)", ""),
                   "ratio": ("value / bound (> 1: the bound is broken; with a 0 bound, the value itself)", ONE)},
}
BASE = {"t": ("simulated time (for a trajectory: its time grid)", S), "step": ("controller step", ONE),
        "t0": ("simulated time of the message (the grid's start)", S)}


def field_entry(topic: str, key: str) -> tuple[str, str] | None:
    """``(description, unit)`` of a field of ``topic`` (units ``@x``/``@u`` unresolved)."""
    if key in BASE:
        return BASE[key]
    table = FIELDS.get(topic) or (FIELDS["/monitor/*"] if topic.startswith("/monitor/") else {})
    return table.get(key)


def resolve_unit(unit: str, state_units: str, input_units: str) -> str:
    """``@x`` → the plant's state units (``rad,rad/s``), ``@u`` → its input units."""
    return unit.replace("@x", f"[{state_units}]" if "," in state_units else state_units or "state units") \
               .replace("@u", f"[{input_units}]" if "," in input_units else input_units or "input units")
