# AMPC where Ch. 2 Theorem 1 is certified, every item analytic (`rampc check` says
# guaranteed): a linear plant written as expressions whose box X is robustly invariant with
# the input held at 0 (h ≡ 0), so Theorem 1's candidate — the shifted plan with h appended —
# is an open-loop input of Problem 2. On the aircraft no box is (docs/algorithms.md §7): on
# x1 = b1 the field −0.1686 b1 + 0.9562 x2 + w1 has no input, which needs b1 ≥ 5.67 b2, and
# on x2 = b2 with u = 0 it needs 0.4002 b1 ≤ 0.3393 b2. Here, on every face of X = [−2, 2]²,
# the field points in by at least 1.6 − θ = 0.89 (θ = 0.5√2).
#   rampc check scenarios/ode_ampc_certified.yaml
#   rampc sweep scenarios/ode_ampc_certified.yaml --seeds 0..63
name: ode_ampc_certified
description: >
  Linear two-state plant (plant ode: ẋ1 = −x1 + 0.2x2, ẋ2 = 0.1x1 − x2 + u), AMPC with hard
  robust node constraints and X_f = X, Δ = [0.5, 0.5]ᵀ sin(0.4πt), 10 s: every assumption of
  Ch. 2 Theorem 1 analytic (X_f robustly invariant under h ≡ 0); none remains unproven.
seed: 0
duration: 10.0

plant:
  type: ode
  states:
    - {name: x1, min: -2, max: 2}
    - {name: x2, min: -2, max: 2}
  inputs:
    - {name: u, min: -2, max: 2}
  rhs:
    x1: -x1 + 0.2*x2
    x2: 0.1*x1 - x2 + u
  x0: [1.5, -1.5]
  constants: {l_x: 1.1513, l_u: 1.0}   # ‖A‖₂ = 1.15125, ‖B‖₂ = 1 (the check recomputes both)

controller:
  type: ampc
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 1.0]
    R: [0.01]
    P: [1.0, 1.0]
  terminal_set: X
  a: 1.0
  T_s: 0.01
  # Assumption 1 for Δ = [0.5, 0.5]ᵀ sin(0.4πt): b_Δ = 0.5√2 = 0.70710678, l_t = b_Δt =
  # 0.5√2·0.4π = 0.88857659 (rounded up), the rest 0.
  uncertainty:
    l_delta: 0.0
    l_t: 0.8885766
    b_delta: 0.7071068
    l_delta_t: 0.0
    b_delta_t: 0.8885766
    l_delta_x: 0.0
    b_delta_x: 0.0
  constraints: set       # exact support-function tightening (QP path): every Δ of W_k
  soft_constraints: null # hard: the guarantee needs them
  # No cutting planes: they change only the worst-case cost estimate (the constraints are
  # exact either way), and with cuts DAQP reports `cycling` on about half the updates here.
  cuts: 0

disturbance:
  type: sinusoid
  amplitude: [0.5, 0.5]
  frequency: 0.2

noise:
  type: none

backend:
  type: sim
