# Tube MPC (Mayne, Seron, Raković 2005) on the short-period aircraft, Yang (2021) §2.3 case (c)
# tracking x1 → 2, Fig 2.6: identical to aircraft_minmax_tracking.yaml except the controller
# (ancillary LQR feedback, RKKM mRPI outer approximation Z of the error system for the
# disturbance Ω induces on one period). A robust baseline for AMPC:
# rampc_cli/controllers/tube.py.
name: aircraft_tube_tracking
description: >
  Short-period aircraft, tube MPC (W from Ω, softened) tracking x1 → 2 (L = (x1 − 2)² + 0.01u², V_f = (x1 − 2)²),
  Δ = [1, 1]ᵀ sin(0.4πt), 10 s (Fig 2.6 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]      # as aircraft_nmpc.yaml (the dissertation prints no initial state)

controller:
  type: tube
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 0.0]     # L = (x1 − 2)² + 0.01 u²
    R: [0.01]
    P: [1.0, 0.0]     # V_f = (x1 − 2)²
    x_ref: [2.0, 0.0] # x2's reference is irrelevant (zero weight)
  terminal_set: X     # X_f = X
  # Assumption 1 for Δ(t, x) = [1, 1]ᵀ sin(ωt), ω = 0.4π (state-independent):
  #   ‖Δ(t,x) − Δ(τ,y)‖ = √2 |sin ωt − sin ωτ| ≤ √2 ω |t − τ|  ⇒ l_Δ = 0, l_t = √2·0.4π
  #   ‖Δ(t, 0)‖ ≤ √2                                            ⇒ b_Δ = √2
  #   ‖∂Δ/∂t‖ = √2 ω |cos ωt| ≤ √2 ω                             ⇒ l_Δt = 0, b_Δt = √2·0.4π
  #   ∂Δ/∂x = 0                                                 ⇒ l_Δx = b_Δx = 0
  # (√2 = 1.41421356…, √2·0.4π = 1.77715317…; rounded up so they stay bounds.)
  # Then θ = √2, r = √2·0.4π, and φ(x_k, τ) = γ + l_t τ reaches θ after ≈ 0.77 s.
  uncertainty:
    l_delta: 0.0
    l_t: 1.77715318
    b_delta: 1.41421357
    l_delta_t: 0.0
    b_delta_t: 1.77715318
    l_delta_x: 0.0
    b_delta_x: 0.0
  # K: the LQR gain of the REGULATION cost (Q = I, R = 0.01) on the exact ZOH discretisation
  # at δ, as in aircraft_tube_soft.yaml. The default (feedback: lqr) would be the LQR gain of
  # this tracking cost (Q = diag(1, 0)), K = [7.06, 2.80]: with Ω = B(√2) its KZ spans ±3.785 >
  # 2, U ⊖ KZ is empty by 1.785 (hard is refused), and softened every update is relaxed (the
  # slack on the empty input rows acts as a penalty ρ|v|: RMS x1 − 2 = 1.197, cost 14.4, no
  # guarantee at any update). With this K: Z spans ±[1.636, 1.376], X ⊖ Z = ±[0.364, 0.624],
  # U ⊖ KZ = ±0.063: the tube keeps the nominal x1 ≤ 0.364, far from the target 2 (robust
  # MPC for all of Ω cannot approach the boundary of X), and only the first updates, while
  # no nominal plan from x0 = [1, 1] exists, are relaxed (exact ℓ1 penalty).
  feedback: [[4.07732919, 5.53205357]]
  epsilon: 1.0e-3     # RKKM accuracy: Z ⊆ F_∞ ⊕ B_∞(ε)
  w_directions: 4     # W̄: the octagon ⊇ W (2 = its bounding box)
  constraints: soft
  soft_penalty: 1000.0

disturbance:
  type: sinusoid
  amplitude: [1.0, 1.0]
  frequency: 0.2      # Hz: sin(2π·0.2·t) = sin(0.4πt)

noise:
  type: none          # Lemma 1 assumes exact measurements

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
