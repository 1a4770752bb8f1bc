# Tube MPC (Mayne, Seron, Raković 2005) on the short-period aircraft, Yang (2021) §2.3 case (a)
# sinusoid, Fig 2.3: identical to aircraft_minmax.yaml except the controller (ancillary LQR
# feedback, RKKM mRPI outer approximation Z of the error system for the disturbance Ω induces
# on one period). A robust baseline for AMPC: rampc_cli/controllers/tube.py.
name: aircraft_tube_soft
description: >
  Short-period aircraft, tube MPC (W from Ω, softened), Δ = [1, 1]ᵀ sin(0.4πt), 10 s
  (Fig 2.3 setting).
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
    Q: [1.0, 1.0]     # L = xᵀx + 0.01 u²
    R: [0.01]
    P: [1.0, 1.0]     # V_f = xᵀx
  terminal_set: X     # X_f = X
  # Assumption 1 for Δ(t, x) = [1, 1]ᵀ sin(ωt), ω = 0.4π (state-independent):
  #   ‖Δ(t,x) − Δ(τ,y)‖ = √2 |sin ωt − sin ωτ| ≤ √2 ω |t − τ|  ⇒ l_Δ = 0, l_t = √2·0.4π
  #   ‖Δ(t, 0)‖ ≤ √2                                            ⇒ b_Δ = √2
  #   ‖∂Δ/∂t‖ = √2 ω |cos ωt| ≤ √2 ω                             ⇒ l_Δt = 0, b_Δt = √2·0.4π
  #   ∂Δ/∂x = 0                                                 ⇒ l_Δx = b_Δx = 0
  # (√2 = 1.41421356…, √2·0.4π = 1.77715317…; rounded up so they stay bounds.)
  # Then θ = √2: min-max uses W ≡ Ω = B(√2) over the whole horizon.
  uncertainty:
    l_delta: 0.0
    l_t: 1.77715318
    b_delta: 1.41421357
    l_delta_t: 0.0
    b_delta_t: 1.77715318
    l_delta_x: 0.0
    b_delta_x: 0.0
  feedback: lqr       # K: LQR of this cost on the exact ZOH discretisation at δ
  epsilon: 1.0e-3     # RKKM accuracy: Z ⊆ F_∞ ⊕ B_∞(ε)
  w_directions: 4     # W̄: the octagon ⊇ W (2 = its bounding box)
  # W ≡ Ω = B(√2) over one period: W̄ (octagon) ⊆ {|w| ≤ [0.1404, 0.1390]}; with the LQR K the
  # mRPI outer bound Z spans ±[1.636, 1.376], KZ ±1.937: X ⊖ Z = ±[0.364, 0.624] and
  # U ⊖ KZ = ±0.063 are non-empty but no nominal plan from x0 = [1, 1] exists (validation
  # refuses constraints: hard; with the bounding box of W, w_directions: 2, KZ spans ±2.317 and
  # U ⊖ KZ is empty by 0.317). aircraft_tube.yaml is the hard tube at a = 0.5. Softened here:
  # exact ℓ1 penalty on the tightened rows; the updates with a positive slack are logged as
  # relaxed (the tube guarantee does not hold for them).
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
