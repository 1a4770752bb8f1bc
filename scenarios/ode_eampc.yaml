# EAMPC on a plant written in the scenario (plant type `ode`): a damped, normalised pendulum
#   θ̇ = ω,  ω̇ = −sin θ − b ω + τ
# on |θ|, |ω|, |τ| ≤ 1. The right-hand side is control affine with a constant input matrix
# (∂f/∂τ = [0, 1]), which rampc derives from the expressions, so eampc runs on it.
# Constants in the ∞-norm over X: l_x = max‖∂f/∂x‖∞ = max(1, |cos θ| + b) = 1.1, and
# max_X ‖drift‖∞ = max(|ω|, |sin θ| + b|ω|) ≤ 1 (sin 1 + 0.1 < 1).
#   rampc run scenarios/ode_eampc.yaml; rampc run scenarios/ode_nmpc.yaml
#   rampc compare runs/ode_eampc/<run> runs/ode_nmpc/<run>
name: ode_eampc
description: >
  A pendulum written as expressions (plant ode), explicit adaptive MPC: T = 0.05 s, N = 4,
  Γ = 0.04, (4.21) tightening with l_x = 1.1, f_max = 1.
seed: 0
duration: 3.0

plant:
  type: ode
  states:
    - {name: theta, unit: rad, min: -1, max: 1}
    - {name: omega, unit: rad/s, min: -1, max: 1}
  inputs:
    - {name: tau, unit: rad/s^2, min: -1, max: 1}
  parameters: {b: 0.1}
  rhs:
    theta: omega
    omega: -sin(theta) - b*omega + tau
  x0: [0.6, -0.4]
  constants: {l_x: 1.1, l_u: 1.0, f_max: 1.0}

controller:
  type: eampc
  horizon: 0.2
  T: 0.05
  Gamma: 0.04
  cost: {Q: [1.0, 1.0], R: [0.1], P: [1.0, 1.0]}
  stage_cost: riemann
  norm: inf
  tightening: theory
  node_sets: uniform
  terminal_set: tightened
  solver: auto
  explicit:
    sigma_box: {lower: [-1.0, -1.0], upper: [1.0, 1.0]}
    max_regions: 2000
    time_limit: 30.0
    samples: 2000

noise:
  type: none
