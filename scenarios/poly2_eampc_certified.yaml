# EAMPC on the nonlinear 2-state example of Yang (2021) §4.7 (docs/algorithms.md §5 poly2; Table 4.2,
# Figs 4.4–4.6). Compare with scenarios/poly2_nmpc.yaml (same cost, horizon, period, x0):
#   rampc run scenarios/poly2_eampc.yaml; rampc run scenarios/poly2_nmpc.yaml
#   rampc compare runs/poly2_eampc/<run> runs/poly2_nmpc/<run>
name: poly2_eampc_certified
description: >
  poly2, explicit adaptive MPC: T = 0.05 s, N = 4, Γ = 0.04, uniform tightening (4.21) to
  ‖x‖∞ ≤ 3.378, explicit mp-QP partition in θ = (x_k, σ_k), DAQP fallback outside it.
seed: 0
duration: 3.0

plant:
  type: poly2
  # The dissertation prints no initial state. x0 = (3.5, −3.5) is the largest symmetric
  # corner inside §4.7's uniform tightened set X̄_N = {‖x‖∞ ≤ 3.52}; it is kept under the
  # default (4.21) sets (X̄_N = 3.378): node 0 is not constrained, the first FHOCP is
  # feasible from there, and Theorem 1's x(t0) ∈ X ⊖ B(Tφ(T)) = {‖x‖∞ ≤ 4.85} holds. In this quadrant the quadratic term 0.1x1² pushes x1
  # away from 0 (ẋ1 = +2.1 at u = 0) while the cubic −0.1x2³ pulls x2 in (ẋ2 = +6.0),
  # so both nonlinearities matter on the way to the origin.
  x0: [3.5, -3.5]

controller:
  type: eampc
  horizon: 0.008        # N·T: N = 4 prediction steps (§4.7)
  T: 0.002              # T [s]
  Gamma: 0.04           # Γ of (4.11) (§4.7)
  cost:                 # L = ¼(xᵀx + uᵀu), V_f = ¼xᵀx (§4.7)
    Q: [0.25, 0.25]
    R: [0.25, 0.25]
    P: [0.25, 0.25]
  # riemann: J = Σ T·L + V_f, the same ∫L dt + V_f that nmpc minimises and `rampc`
  # scores; `--set controller.stage_cost=sum` gives (4.9) as printed (Σ L + V_f), whose
  # inputs are ~20× more expensive relative to the terminal cost (see Table 4.2 notes).
  stage_cost: riemann
  l_x: 8.001
  f_max: 15.001
  norm: inf             # §4.7 uses the uniform norm
  # (4.21) as printed (the default, what Theorem 1 needs): ‖x‖∞ ≤ 5, 4.708, 4.413, 3.970,
  # 3.378. `--set controller.tightening=example` gives §4.7's printed 4.85, 4.56, 4.12,
  # 3.52 (they drop the inter-sample margin Tφ(T) = 0.146: a heuristic).
  tightening: theory
  node_sets: per_step
  terminal_set: tightened
  solver: auto
  explicit:
    # θ = (x, σ): x over X, σ over a box that holds f(X) (f1 ∈ [−1.25, 3.75], f2 ∈ [−15, 15])
    sigma_box: {lower: [-15.0, -15.0], upper: [15.0, 15.0]}
    max_regions: 5000
    time_limit: 120.0
    samples: 20000

noise:
  type: none

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
