# EAMPC on the two-link planar arm of Yang (2021) §5.2 (docs/algorithms.md §5 twolink; Figs 5.2–5.3):
# T = 0.1 s, Γ = 0.1, 40 prediction steps, 12 s, from θ = (1, −2) rad at rest.
#   rampc run scenarios/twolink_eampc.yaml
#   rampc figure sigma runs/twolink_eampc/<run> --out sigma.png      (Fig 5.3)
#   rampc compare runs/twolink_eampc/<run> --plot states.png          (Fig 5.2)
name: twolink_eampc
description: >
  Two-link arm in Hamiltonian form [θ; p], EAMPC with N = 40, T = 0.1 s, Γ = 0.1; the
  80-variable, 8-parameter mp-QP decouples into one 2-parameter mp-QP per joint momentum,
  each solved explicitly and completely.
seed: 0
duration: 12.0

plant:
  type: twolink
  x0: [1.0, -2.0, 0.0, 0.0]   # θ = (1, −2) rad (§5.2), at rest: p = 0
  # torque limits |τ| ≤ (10, 5) N·m, |θ| ≤ π, |p| ≤ 2 (the plant's defaults, see its docs)

controller:
  type: eampc
  horizon: 4.0          # N·T: N = 40 prediction steps (§5.2)
  T: 0.1                # T [s] (§5.2)
  Gamma: 0.1            # Γ (§5.2)
  # The dissertation prints no weights for §5.2. In (4.8) with B = [0; I] the predicted
  # angles θ̄^i = θ_k + iTσ_θ do not depend on ū: EAMPC shapes only the momentum, and the
  # angles go to 0 because θ = 0 (hanging) is the stable equilibrium under gravity and
  # the controller damps p. Unit weights give the smooth convergence of Fig 5.2; with
  # R = 10 the arm swings, with R = 100 it tumbles (θ2 winds up).
  cost:
    Q: [1.0, 1.0, 1.0, 1.0]
    R: [1.0, 1.0]
    P: [1.0, 1.0, 1.0, 1.0]
  stage_cost: sum       # (4.9) as printed
  # l_x defaults to the plant's sampled estimate 213.3 (∞-norm), f_max = l_x·π. Then
  # (4.21) gives ε_1 ≈ 1.6·10³ and ε_40 ≈ 1.3·10⁶ (the controller's first event prints
  # them), absurdly larger than X; and the predicted angles drift with σ_θ for 4 s. The
  # dissertation imposes no state constraints in §5.2 and neither does this scenario
  # (inputs only; the state box is still scored by the run metrics).
  tightening: none
  state_constraints: false
  terminal_set: none
  solver: auto          # explicit; DAQP only outside the parameter box (an event says so)
  explicit:
    # θ = (θ, p, σ_θ, σ_p): X for (θ, p); σ_θ = θ̇ within ±5 rad/s, σ_p within ±10 N·m
    sigma_box: {lower: [-5.0, -5.0, -10.0, -10.0], upper: [5.0, 5.0, 10.0, 10.0]}
    # With inputs-only constraints the mp-QP decouples (found from the matrices): per joint
    # j the 40 torques of j, θ_j = (p_j, σ_p,j); the angles and σ_θ do not enter the law.
    # Two partitions (35 and 495 regions), complete, ~3 s once, then cached.
    samples: 20000

noise:
  type: none

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
