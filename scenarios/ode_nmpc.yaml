# Nominal NMPC on a plant written in the scenario (plant type `ode`): the damped, normalised
# pendulum of scenarios/ode_eampc.yaml, same cost and x0 (compare the two runs).
# `rampc init NAME --plant ode` writes a commented template of such a file;
# docs/your-own-system.md walks from it to a run and a comparison.
name: ode_nmpc
description: >
  A pendulum written as expressions (plant ode): θ̇ = ω, ω̇ = −sin θ − bω + τ, nominal NMPC,
  δ = 0.05 s, horizon 0.5 s.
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
  type: nmpc
  period: 0.05
  horizon: 0.5
  cost: {type: quadratic, Q: [1.0, 1.0], R: [0.1]}

noise:
  type: none
