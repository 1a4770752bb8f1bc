# Nominal NMPC (Δ̂ ≡ 0) on poly2 under the disturbance of poly2_ampc.yaml: the nominal
# baseline of the nonlinear AMPC comparison (docs/algorithms.md §2, "Baseline nominal MPC").
# Same plant, x0, cost, horizon, period and disturbance realisation as poly2_ampc.yaml and
# poly2_minmax.yaml; the multiple-shooting NLP (RK4, IPOPT) on the nominal model.
name: poly2_nmpc_disturbed
description: >
  poly2 (nonlinear), nominal NMPC, Δ = [1.5, −1] + 0.5[1, 1]ᵀ sin(0.2πt), T = 1 s, δ = 0.1 s, 10 s.
seed: 0
duration: 10.0

plant:
  type: poly2
  x0: [3.5, -3.5]

controller:
  type: nmpc
  horizon: 1.0
  period: 0.1
  cost:
    Q: [0.25, 0.25]
    R: [0.25, 0.25]
    P: [0.25, 0.25]
  terminal_set: X
  solver: nlp
  substeps: 4

disturbance:
  type: sinusoid
  amplitude: [0.5, 0.5]
  frequency: 0.1
  offset: [1.5, -1.0]

noise:
  type: none

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
