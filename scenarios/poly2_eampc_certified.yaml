# EAMPC on poly2 (Yang 2021 §4.7) with every assumption of Theorems 1–3 computed, not assumed:
# `rampc check scenarios/poly2_eampc_certified.yaml` says guaranteed. What it takes:
# - l_x = 8.001, f_max = 15.001: the certified ∞-norm constants over X (|∂f2/∂x2| = 0.3·25 +
#   0.5; |f2| ≤ 2.5 + 12.5), not §4.7's 2.5 and 12.5 (below the certified lower bounds).
# - node_sets: per_step: X̄_i at node i. Theorem 2's shifted plan needs S_{i+1} ⊕ B(γ_i) ⊆ S_i;
#   (4.21)'s per-step sets meet it with equality, the uniform X̄_N of §4.7 misses by γ_{N−1}.
# - T = 0.002 s (N = 4 as §4.7): (4.23) asks one step of h = sat_U(−B⁺(x/T + f(x))) to move
#   X̄_N ⊕ B(γ_3) into X̄_N ⊖ B(Tφ(4T)): a shrink of γ_3 + Tφ(4T) ≈ 1643 T² against T·max|u2| = 5T
#   (x2's input), so T ≤ 0.003. At T = 0.002: γ_3 = 0.00334, Tφ(4T) = 0.00323, and the interval
#   enclosure of the one-step map (guarantees/eampc_terminal.py) proves (4.23) on all of X̄_N =
#   {‖x‖∞ ≤ 4.991} (terminal_set: tightened; terminal_set: certified finds the same box).
#   At §4.7's T = 0.05 no box works: the shrink needed is 1.16, one step removes 0.25.
# - (4.25)'s d is bounded over the same boxes (d ≤ 12.46), so Theorem 3's UUB holds with it.
# The price: a horizon of N·T = 8 ms, i.e. the FHOCP is nearly a one-step law; x(t) ∈ X is
# guaranteed between the samples (Theorem 1), the monitors sigma_error and model_mismatch
# check Lemmas 1–2 on the dense truth.
#   rampc check scenarios/poly2_eampc_certified.yaml
#   rampc run scenarios/poly2_eampc_certified.yaml
name: poly2_eampc_certified
description: >
  poly2, explicit adaptive MPC with a complete warrant: certified l_x = 8.001, f_max = 15.001,
  T = 2 ms, N = 4, Γ = 0.04, per-step (4.21) sets, (4.23) certified on X̄_N: guaranteed.
seed: 0
duration: 3.0

plant:
  type: poly2
  # x0 as poly2_eampc.yaml: Theorem 1's x(t0) ∈ X ⊖ B(Tφ(T)) holds (margin 1.5), and the
  # first FHOCP is feasible (the check's premise "feasible at t0" is checked by the run).
  x0: [3.5, -3.5]

controller:
  type: eampc
  horizon: 0.008        # N·T: N = 4 prediction steps (§4.7)
  T: 0.002              # T [s] (§4.7: 0.05; see the header for why 2 ms)
  Gamma: 0.04           # Γ of (4.11) (§4.7)
  cost:                 # L = ¼(xᵀx + uᵀu), V_f = ¼xᵀx (§4.7)
    Q: [0.25, 0.25]
    R: [0.25, 0.25]
    P: [0.25, 0.25]
  # riemann: J = Σ T·L + V_f, the same ∫L dt + V_f that nmpc minimises and `rampc`
  # scores; `--set controller.stage_cost=sum` gives (4.9) as printed (Σ L + V_f), whose
  # inputs are ~20× more expensive relative to the terminal cost (see Table 4.2 notes).
  stage_cost: riemann
  l_x: 8.001            # certified ≤ 8 over X (rampc check); 8.001 clears the rounding
  f_max: 15.001         # certified ≤ 15 over X
  norm: inf             # §4.7 uses the uniform norm
  # (4.21) as printed: ε_i = 0.00166, 0.00333, 0.00584, 0.00918 (‖x‖∞ ≤ 4.998 … 4.991).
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
