# Multi-stage (scenario-tree) MPC, robust horizon 1 (Lucia et al. 2013, do-mpc's robust MPC),
# on the short-period aircraft, Yang (2021) §2.3 case (b) state-dependent, Figs 2.4–2.5:
# identical to aircraft_minmax_statedep.yaml except the controller. Branches: the centre of Ω
# and the 4 vertices of its bounding box [−θ, θ]² (each disturbance held constant over the
# horizon), first input shared.
name: aircraft_multistage_statedep
description: >
  Short-period aircraft, multi-stage MPC (5 branches from Ω), Δ = [[0.3, 0.1], [0, −0.2]] x + 0.2 [1, 1]ᵀ sin(0.4πt), 10 s
  (Figs 2.4–2.5 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]      # as aircraft_nmpc.yaml (the dissertation prints no initial state)

controller:
  type: multistage
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 1.0]     # L = xᵀx + 0.01 u²
    R: [0.01]
    P: [1.0, 1.0]     # V_f = xᵀx
  terminal_set: X     # X_f = X
  # Assumption 1 for Δ(t, x) = M x + 0.2 [1, 1]ᵀ sin(ωt), M = [[0.3, 0.1], [0, −0.2]],
  # ω = 0.4π, with ‖M‖₂ = √(0.07 + √0.0013) = 0.32566165…:
  #   ‖Δ(t,x) − Δ(τ,y)‖ ≤ ‖M‖‖x − y‖ + 0.2√2 ω |t − τ|  ⇒ l_Δ = ‖M‖₂, l_t = 0.2√2·0.4π
  #   ‖Δ(t, 0)‖ ≤ 0.2√2                                 ⇒ b_Δ = 0.2√2 = 0.28284271…
  #   ‖∂Δ/∂t‖ = 0.2√2 ω |cos ωt| ≤ 0.2√2 ω              ⇒ l_Δt = 0, b_Δt = 0.35543064…
  #   ∂Δ/∂x = M, ‖M‖₂ constant                          ⇒ l_Δx = 0, b_Δx = ‖M‖₂
  # (values rounded up so they stay bounds). Then, with X̄ = 2√2, F̄ = 4.807 (the plant's,
  # computed at the vertices of X × U): θ = ‖M‖X̄ + b_Δ = 1.204, r = b_Δt + ‖M‖(F̄ + θ) = 2.313,
  # γ(0.01) = 0.058; φ grows exponentially (rate l_x + l_Δ = 1.34/s) and reaches θ after
  # ≈ 0.25 s, so W_k(t) = Ω over most of the horizon (Fig 2.5). θ uses (2.6) as printed; the
  # true max of ‖Δ‖ over X is smaller (‖Mx‖ ≤ 0.894 at the vertices).
  uncertainty:
    l_delta: 0.32566166
    l_t: 0.35543064
    b_delta: 0.28284272
    l_delta_t: 0.0
    b_delta_t: 0.35543064
    l_delta_x: 0.0
    b_delta_x: 0.32566166
  branches: vertices  # centre + vertices of [−θ, θ]² ⊇ Ω
  # Softened like minmax (exact ℓ1, ρ = 10³): a branch whose constant disturbance drives x
  # out of X from every input sequence must not stop the run; updates with a positive slack
  # are logged as relaxed (/controller/status.relaxed).
  constraints: soft
  soft_penalty: 1000.0

disturbance:
  type: affine_state
  matrix: [[0.3, 0.1], [0.0, -0.2]]
  plus:
    type: sinusoid
    amplitude: [0.2, 0.2]
    frequency: 0.2    # Hz: sin(2π·0.2·t) = sin(0.4πt)

noise:
  type: none          # Lemma 1 assumes exact measurements

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
