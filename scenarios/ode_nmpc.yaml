# Your own system, written in the scenario (plant type `ode`). `rampc init NAME --plant ode`
# copies this file to NAME.yaml; edit it, then:
#   rampc validate NAME.yaml       # every problem as FILE:LINE:COL, a caret under a bad expression
#   rampc check NAME.yaml          # what the controller's theory needs, and whether it holds
#   rampc run NAME.yaml            # the closed loop, logged to runs/NAME/<run>/
# docs/your-own-system.md walks through it (a baseline to compare against, a plugin package).
#
# The example: a damped, normalised pendulum θ̇ = ω, ω̇ = −sin θ − b ω + τ with nominal NMPC
# (scenarios/ode_eampc.yaml runs EAMPC on the same plant and cost).
name: ode_nmpc
description: >
  A pendulum written as expressions (plant ode): θ̇ = ω, ω̇ = −sin θ − bω + τ, nominal NMPC,
  δ = 0.05 s, horizon 0.5 s.
seed: 0
duration: 3.0             # simulated seconds

plant:
  type: ode
  # The states x, in order: the names the expressions use, a unit (for plots and tables) and
  # the bounds of the box X (the controllers keep x in it; the metrics report leaving it).
  states:
    - {name: theta, unit: rad, min: -1, max: 1}
    - {name: omega, unit: rad/s, min: -1, max: 1}
  # The inputs u, in order, with the box U (the actuator saturates at its bounds).
  inputs:
    - {name: tau, unit: rad/s^2, min: -1, max: 1}
  # Named constants. Optional `define:` gives named intermediate expressions, each usable by
  # those after it and by rhs (e.g. an Arrhenius rate, scenarios/cstr_nmpc.yaml).
  parameters: {b: 0.1}
  # One expression per state: ẋ_i = f_i(x, u). Grammar: numbers, names, + - * / ** (not ^),
  # unary -, parentheses, sin cos tan asin acos atan sinh cosh tanh exp log log10 sqrt abs
  # sign, atan2 pow hypot, min max, and pi. Nothing is run as Python: the text is parsed and
  # mapped to CasADi SX. Quote an expression that starts with a YAML character ([ { ' " …).
  rhs:
    theta: omega
    omega: -sin(theta) - b*omega + tau
  x0: [0.6, -0.4]         # the initial state, in X; every expression must be finite there
  # rampc derives from the expressions whether f is linear (then tube MPC and the QP paths
  # run) or control affine with a constant input matrix (then EAMPC runs). Constants you know
  # enable the robust controllers: l_x (ampc, minmax, multistage, eampc), L_f (lampc).
  # Here, in the ∞-norm over X: ‖∂f/∂x‖∞ ≤ max(1, |cos θ| + b) = 1.1, ‖∂f/∂u‖∞ = 1 and
  # max_X ‖drift‖∞ ≤ 1.
  constants: {l_x: 1.1, l_u: 1.0, f_max: 1.0}
  # How the disturbance enters: `additive` (Δ ∈ Rⁿ on every ẋ_i, the default) or an n×p
  # matrix E, ẋ = f(x, u) + E Δ with Δ ∈ Rᵖ: e.g. [[0], [1]], a torque on ω̇ only (then
  # disturbance: is sized p = 1). The model is continuous-time (time: discrete is refused).
  # disturbance_input: additive

controller:
  type: nmpc              # `rampc list` shows which controllers run on which plant
  period: 0.05            # δ [s]: the input is held for δ
  horizon: 0.5            # prediction horizon [s]
  cost: {type: quadratic, Q: [1.0, 1.0], R: [0.1]}   # ∫ xᵀQx + uᵀRu dt (+ x_ref, u_ref, P)

noise:
  type: none              # measurement noise; `rampc list noise`
# disturbance: Δ(t, x), added to every ẋ_i, or E Δ (`rampc list disturbances`), e.g.
#   disturbance: {type: sinusoid, amplitude: [0.0, 0.1], frequency: 0.5}
