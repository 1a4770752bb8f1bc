# Nominal MPC (Δ̂ ≡ 0) on the short-period aircraft under the sinusoidal disturbance of
# Yang (2021) §2.3, first simulation (docs/algorithms.md §5 (a)). Baseline for the AMPC / min-max runs.
name: aircraft_nmpc
description: >
  Short-period aircraft, nominal MPC baseline, Δ = [1, 1]ᵀ sin(0.4πt), 10 s (Fig 2.3 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  # The dissertation prints no initial state; [1, 1] starts well inside X = {|x_i| ≤ 2}
  # with a transient large enough to see the controllers differ.
  x0: [1.0, 1.0]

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
