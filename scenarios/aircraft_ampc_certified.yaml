# AMPC on the short-period aircraft where Ch. 2 Theorem 1 is certified, every constant in
# closed form (`rampc check` says guaranteed). Two changes from aircraft_ampc.yaml, both
# forced by Assumption 2 (ii): on the face x1 = 2 of X the field is
# ẋ1 = −0.1686·2 + 0.9562 x2 + w1, which no input reaches, and at x2 = 2 it points out by
# 1.575 + θ > 0, so X_f = X is invariant under no h at all. A thin box X_f = [−2, 2] × [−0.2, 0.2]
# is: on x1 = ±2 the field points in by 0.146 − θ, on x2 = ±0.2 a linear h does it, so θ must
# be below 0.146 — the disturbance is 20× smaller than Fig 2.3's. Node and terminal
# constraints are hard (no ℓ1 softening): the guarantee needs them.
#   rampc check scenarios/aircraft_ampc_certified.yaml
#   rampc sweep scenarios/aircraft_ampc_certified.yaml --seeds 0..63
name: aircraft_ampc_certified
description: >
  Short-period aircraft, AMPC with hard robust constraints and a box terminal set made
  robustly invariant by a linear h (constructed by rampc check), Δ = [0.05, 0.05]ᵀ sin(0.4πt),
  10 s: every assumption of Ch. 2 Theorem 1 analytic; none remains unproven.
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]

controller:
  type: ampc
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 1.0]
    R: [0.01]
    P: [1.0, 1.0]
  terminal_set: {lower: [-2.0, -0.2], upper: [2.0, 0.2]}
  a: 1.0
  T_s: 0.01
  # Assumption 1 for Δ = [0.05, 0.05]ᵀ sin(0.4πt): b_Δ = 0.05√2 = 0.0707107, l_t = b_Δt =
  # 0.05√2·0.4π = 0.0888577 (rounded up), the rest 0 (aircraft_ampc.yaml derives them).
  uncertainty:
    l_delta: 0.0
    l_t: 0.0888577
    b_delta: 0.0707107
    l_delta_t: 0.0
    b_delta_t: 0.0888577
    l_delta_x: 0.0
    b_delta_x: 0.0
  constraints: set
  soft_constraints: null
  cuts: 2

disturbance:
  type: sinusoid
  amplitude: [0.05, 0.05]
  frequency: 0.2

noise:
  type: none

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
