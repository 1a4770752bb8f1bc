# Adaptive min-max MPC (AMPC) on the short-period aircraft under the sinusoidal disturbance of
# Yang (2021) §2.3, first simulation (docs/algorithms.md §5 (a), Fig 2.3). Compare with aircraft_minmax.yaml
# (same plant, x0, cost, horizon and disturbance realisation) and aircraft_nmpc.yaml:
#   rampc compare runs/aircraft_ampc/<run> runs/aircraft_minmax/<run> --plot fig23.png
name: aircraft_ampc
description: >
  Short-period aircraft, AMPC (piecewise-constant adaptive estimator + predicted sets W_k(t)),
  Δ = [1, 1]ᵀ sin(0.4πt), 10 s (Fig 2.3 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]      # as aircraft_nmpc.yaml (the dissertation prints no initial state)

controller:
  type: ampc
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 1.0]     # L = xᵀx + 0.01 u²
    R: [0.01]
    P: [1.0, 1.0]     # V_f = xᵀx
  terminal_set: X     # X_f = X
  # The dissertation prints neither a nor T_s. With the piecewise-constant law the error
  # x̃ resets every sample whatever a is ((2.12)), so a only enters γ(T_s) through
  # (1 − e^{−aT_s})θ: a small a is best; a = 1 keeps Υ(T_s) = 99.5 ≈ 1/T_s, far from 0 and
  # ∞ (Remark 3). T_s = 0.01 s = δ/10 ≪ δ gives γ = 2rT_s + (1 − e^{−aT_s})θ ≈ 0.0496.
  a: 1.0
  T_s: 0.01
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
  # Node constraints robust for every disturbance of the outer sets W_k (exact support-
  # function tightening, rampc_cli/minmax.py); softened by an exact ℓ1 penalty where the
  # open-loop robust problem has no solution (the tube reaches X near the horizon's end).
  constraints: set
  soft_constraints: 1000.0
  cuts: 2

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
