# Multi-stage (scenario-tree) MPC, robust horizon 1 (Lucia et al. 2013; do-mpc's robust
# method) on poly2 under the disturbance of poly2_ampc.yaml: the nonlinear tree as one NLP
# (RK4, IPOPT; rampc_cli/solvers/multistage_nlp.py), branches at the centre and the 4
# vertices of [−θ, θ]² ⊇ Ω, the first input shared. Same plant, x0, cost, horizon, period
# and disturbance as poly2_ampc.yaml, poly2_minmax.yaml and poly2_nmpc_disturbed.yaml.
name: poly2_multistage
description: >
  poly2 (nonlinear), multi-stage MPC (5 branches from Ω), Δ = [1.5, −1] + 0.5[1, 1]ᵀ sin(0.2πt),
  T = 1 s, δ = 0.1 s, 10 s.
seed: 0
duration: 10.0

plant:
  type: poly2
  x0: [3.5, -3.5]       # as poly2_eampc (the dissertation prints none)

controller:
  type: multistage
  horizon: 1.0          # T [s]
  period: 0.1           # δ [s] -> N = 10 held inputs
  cost:                 # L = ¼(xᵀx + uᵀu), V_f = ¼xᵀx (§4.7)
    Q: [0.25, 0.25]
    R: [0.25, 0.25]
    P: [0.25, 0.25]
  terminal_set: X
  solver: auto          # poly2 is not linear: the scenario-tree NLP (IPOPT), RK4 prediction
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
  branches: vertices    # centre + vertices of [−θ, θ]² ⊇ Ω = B(θ)
  constraints: soft     # exact ℓ1, as the others
  soft_penalty: 1000.0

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
