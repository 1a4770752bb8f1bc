# Classic min-max MPC (W_k(t) ≡ Ω, no estimator) on the short-period aircraft under the
# state-dependent uncertainty of Yang (2021) §2.3, second simulation (docs/algorithms.md §5 (b)): identical
# to aircraft_ampc_statedep.yaml except the controller type (and no a, T_s).
name: aircraft_minmax_statedep
description: >
  Short-period aircraft, classic min-max MPC (W ≡ Ω), Δ = [[0.3, 0.1], [0, −0.2]] x + 0.2 [1, 1]ᵀ sin(0.4πt), 10 s
  (Figs 2.4–2.5 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]      # as aircraft_nmpc.yaml (the dissertation prints no initial state)

controller:
  type: minmax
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
  # Node constraints robust for every disturbance of Ω (exact support-function tightening,
  # rampc_cli/minmax.py), softened by an exact ℓ1 penalty where no input sequence can meet
  # them (the run logs a warning when the tube for Ω alone exceeds X: then the open-loop
  # robust problem is infeasible from every state).
  constraints: set
  soft_constraints: 1000.0
  cuts: 2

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
