# Nominal MPC (Δ̂ ≡ 0) on the short-period aircraft under the state-dependent uncertainty of
# Yang (2021) §2.3, second simulation (docs/algorithms.md §5 (b)): the baseline for
# aircraft_ampc_statedep.yaml and aircraft_minmax_statedep.yaml (same plant, x0, cost, Δ).
name: aircraft_nmpc_statedep
description: >
  Short-period aircraft, nominal MPC, Δ = [[0.3, 0.1], [0, −0.2]] x + 0.2 [1, 1]ᵀ sin(0.4πt), 10 s
  (Figs 2.4–2.5 setting).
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
    Q: [1.0, 1.0]     # L = xᵀx + 0.01 u²
    R: [0.01]
    P: [1.0, 1.0]     # V_f = xᵀx
  terminal_set: X     # X_f = X

disturbance:
  type: affine_state
  matrix: [[0.3, 0.1], [0.0, -0.2]]
  plus:
    type: sinusoid
    amplitude: [0.2, 0.2]
    frequency: 0.2    # Hz: sin(2π·0.2·t) = sin(0.4πt)

noise:
  type: none

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
