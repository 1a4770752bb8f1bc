# Adaptive min-max MPC (AMPC) on a nonlinear plant: the poly2 example of Yang (2021) §4.7
# under a disturbance this scenario defines (Chapter 2 is stated for nonlinear plants; the
# dissertation simulates AMPC on the aircraft only). Problem 2 with the nonlinear prediction
# model: one multiple-shooting NLP (IPOPT) over the centre of W_k, 8 extreme scenarios and
# up to 2 worst-case cuts (rampc_cli/solvers/minmax_nlp.py). Compare with poly2_minmax.yaml
# (the same problem with W ≡ Ω) and poly2_nmpc_disturbed.yaml (nominal NMPC, Δ̂ ≡ 0):
#   rampc compare runs/poly2_ampc/<run> runs/poly2_minmax/<run> runs/poly2_nmpc_disturbed/<run>
name: poly2_minmax
description: >
  poly2 (nonlinear), AMPC with the nonlinear prediction model, Δ = [1.5, −1] + 0.5[1, 1]ᵀ sin(0.2πt),
  T = 1 s, δ = 0.1 s, 10 s.
seed: 0
duration: 10.0

plant:
  type: poly2
  x0: [3.5, -3.5]       # as poly2_eampc (the dissertation prints none)

controller:
  type: minmax
  horizon: 1.0          # T [s]
  period: 0.1           # δ [s] -> N = 10 held inputs
  cost:                 # L = ¼(xᵀx + uᵀu), V_f = ¼xᵀx (§4.7)
    Q: [0.25, 0.25]
    R: [0.25, 0.25]
    P: [0.25, 0.25]
  terminal_set: X
  solver: auto          # poly2 is not linear: the scenario NLP (IPOPT), RK4 prediction
  substeps: 4
  # Assumption 1 for Δ(t, x) = c + a sin(ωt), c = [1.5, −1], a = [0.5, 0.5], ω = 0.2π
  # (state-independent):
  #   ‖Δ(t,x) − Δ(τ,y)‖ = ‖a‖ |sin ωt − sin ωτ| ≤ ‖a‖ω |t − τ|  ⇒ l_Δ = 0, l_t = ‖a‖ω
  #   ‖Δ(t, 0)‖ ≤ max(‖c + a‖, ‖c − a‖) = ‖[2, −0.5]‖ = √4.25    ⇒ b_Δ = √4.25
  #   ‖∂Δ/∂t‖ ≤ ‖a‖ω                                              ⇒ l_Δt = 0, b_Δt = ‖a‖ω
  #   ∂Δ/∂x = 0                                                  ⇒ l_Δx = b_Δx = 0
  # (√4.25 = 2.0615528…, ‖a‖ω = 0.5√2·0.2π = 0.4442883…; rounded up so they stay bounds.)
  # θ = √4.25, r = ‖a‖ω; φ(x_k, τ) = γ + l_t τ (l_Δ = 0: l_x does not enter φ).
  uncertainty:
    l_delta: 0.0
    l_t: 0.44428830
    b_delta: 2.06155282
    l_delta_t: 0.0
    b_delta_t: 0.44428830
    l_delta_x: 0.0
    b_delta_x: 0.0
    # l_x: the Euclidean Lipschitz constant of f on X, max ‖∂f/∂x‖₂ = 7.5234 at
    # |x1| = |x2| = 5 (the plant's l_x = 2.5 is the dissertation's ∞-norm value of §4.7,
    # not a Lipschitz constant); l_u = ‖diag(2, 1)‖₂ = 2.
    l_x: 7.5235
    l_u: 2.0
  # The NLP path has no exact tightening: node constraints for every scenario (as
  # multi-stage MPC), softened by an exact ℓ1 penalty.
  constraints: scenarios
  soft_constraints: 1000.0
  cuts: 2

disturbance:
  type: sinusoid
  amplitude: [0.5, 0.5]
  frequency: 0.1        # Hz: sin(2π·0.1·t) = sin(0.2πt)
  offset: [1.5, -1.0]

noise:
  type: none            # Lemma 1 assumes exact measurements

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
