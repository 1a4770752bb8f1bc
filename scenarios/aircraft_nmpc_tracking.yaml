# Nominal MPC (Δ̂ ≡ 0) tracking y = x1 → 2 on the short-period aircraft, Yang (2021) §2.3,
# third simulation (docs/algorithms.md §5 (c)): the baseline for aircraft_ampc_tracking.yaml and
# aircraft_minmax_tracking.yaml (same plant, x0, cost, disturbance). Nominal MPC constrains
# only the nominal prediction, so with x1's target on the boundary of X the disturbance
# may push the true x1 beyond 2.
name: aircraft_nmpc_tracking
description: >
  Short-period aircraft, nominal MPC tracking x1 → 2 (L = (x1 − 2)² + 0.01u², V_f = (x1 − 2)²),
  Δ = [1, 1]ᵀ sin(0.4πt), 10 s (Fig 2.6 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]      # as aircraft_nmpc.yaml (the dissertation prints no initial state)

controller:
  type: nmpc
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 0.0]     # L = (x1 − 2)² + 0.01 u²
    R: [0.01]
    P: [1.0, 0.0]     # V_f = (x1 − 2)²
    x_ref: [2.0, 0.0] # x2's reference is irrelevant (zero weight)
  terminal_set: X     # X_f = X

disturbance:
  type: sinusoid
  amplitude: [1.0, 1.0]
  frequency: 0.2      # Hz: sin(2π·0.2·t) = sin(0.4πt)

noise:
  type: none

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
