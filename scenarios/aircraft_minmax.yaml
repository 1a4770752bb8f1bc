# Classic min-max MPC baseline (W_k(t) ≡ Ω = B(θ), no estimator) on the short-period aircraft
# under the sinusoidal disturbance of Yang (2021) §2.3 (docs/algorithms.md §5 (a), Fig 2.3): the dashed
# line of Fig 2.3. Identical to aircraft_ampc.yaml except the controller type (and no a, T_s).
name: aircraft_minmax
description: >
  Short-period aircraft, classic min-max MPC (W ≡ Ω), Δ = [1, 1]ᵀ sin(0.4πt), 10 s
  (Fig 2.3 setting).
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
  # Node constraints robust for every disturbance of Ω (exact support-function tightening,
  # rampc_cli/minmax.py). For Ω = B(√2) the open-loop tube of x1 at the last node is 2.08 >
  # 2 = the half-width of X: the robust problem is infeasible from EVERY state (the run logs
  # a warning), so the constraints are softened by an exact ℓ1 penalty (least violation
  # where no input sequence can meet them, exact wherever it can).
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
