# do-mpc's CSTR example (do-mpc repository, examples/CSTR/: template_model.py, template_mpc.py,
# main.py), written as a plant in the scenario (plant type `ode`): a continuously stirred tank
# reactor with the reactions A → B → C and 2A → D (Klatt and Engell 1998). Nothing here is
# Python: the expressions are parsed into CasADi SX (rampc_cli/plants/expressions.py).
#
# Units as do-mpc's: time in hours (period 0.005 h = 18 s, duration 0.25 h = do-mpc main.py's
# 50 steps), concentrations mol/l, temperatures °C, F in 1/h, Q_dot in kJ/h.
#
# Same as do-mpc: model, parameters (α = β = 1, the nominal values), x0, input bounds, state
# bounds, N = 20 steps of t_step = 0.005, stage and terminal cost (C_b − 0.6)².
# Different (rampc has no such options): T_R ≤ 140 is a hard bound here (do-mpc: soft, penalty
# 100); do-mpc penalises input changes (rterm F: 0.1, Q_dot: 1e-3), rampc's quadratic cost
# penalises inputs against u_ref, so R is tiny and u_ref is do-mpc's u0 (30, −6000); do-mpc
# discretises by orthogonal collocation (Radau, degree 2), rampc's NLP by RK4 (one step a period).
#   rampc run scenarios/cstr_nmpc.yaml; rampc run scenarios/cstr_multistage.yaml
#   rampc compare runs/cstr_nmpc/<run> runs/cstr_multistage/<run>
name: cstr_nmpc
description: >
  do-mpc's CSTR (4 states, 2 inputs, Arrhenius kinetics) as an ode plant; nominal NMPC,
  δ = 0.005 h, N = 20, tracking C_b = 0.6 mol/l.
seed: 0
duration: 0.25

plant:
  type: ode
  states:
    - {name: C_a, unit: mol/l, min: 0.1, max: 2.0}
    - {name: C_b, unit: mol/l, min: 0.1, max: 2.0}
    - {name: T_R, unit: degC, min: 50.0, max: 140.0}
    - {name: T_K, unit: degC, min: 50.0, max: 140.0}
  inputs:
    - {name: F, unit: 1/h, min: 5.0, max: 100.0}
    - {name: Q_dot, unit: kJ/h, min: -8500.0, max: 0.0}
  parameters:
    K0_ab: 1.287e12     # 1/h
    K0_bc: 1.287e12     # 1/h
    K0_ad: 9.043e9      # l/(mol h)
    E_A_ab: 9758.3      # K (E_A/R)
    E_A_bc: 9758.3      # K
    E_A_ad: 8560.0      # K
    H_R_ab: 4.2         # kJ/mol A
    H_R_bc: -11.0       # kJ/mol B (exothermic)
    H_R_ad: -41.85      # kJ/mol A (exothermic)
    Rou: 0.9342         # density, kg/l
    Cp: 3.01            # heat capacity, kJ/(kg K)
    Cp_k: 2.0           # coolant heat capacity, kJ/(kg K)
    A_R: 0.215          # reactor wall area, m²
    V_R: 10.01          # reactor volume, l
    m_k: 5.0            # coolant mass, kg
    T_in: 130.0         # inflow temperature, °C
    K_w: 4032.0         # kJ/(h m² K)
    C_A0: 5.1           # inflow concentration of A, mol/l ((5.7 + 4.5)/2)
    alpha: 1.0          # uncertain in do-mpc's robust variant: 0.95, 1, 1.05
    beta: 1.0           # uncertain in do-mpc's robust variant: 0.9, 1, 1.1
  define:
    K_1: beta * K0_ab * exp(-E_A_ab / (T_R + 273.15))
    K_2: K0_bc * exp(-E_A_bc / (T_R + 273.15))
    K_3: K0_ad * exp(-alpha * E_A_ad / (T_R + 273.15))
    T_dif: T_R - T_K
  rhs:
    C_a: F*(C_A0 - C_a) - K_1*C_a - K_3*C_a**2
    C_b: -F*C_b + K_1*C_a - K_2*C_b
    T_R: (K_1*C_a*H_R_ab + K_2*C_b*H_R_bc + K_3*C_a**2*H_R_ad)/(-Rou*Cp) + F*(T_in - T_R) + K_w*A_R*(-T_dif)/(Rou*Cp*V_R)
    T_K: (Q_dot + K_w*A_R*T_dif)/(m_k*Cp_k)
  x0: [0.8, 0.5, 134.14, 130.0]
  # ∞-norm Lipschitz constants of f over X × U, sampled (20 000 points and the 64 corners of
  # X × U; the largest at T_R = 140): estimates, not certified bounds. nmpc does not use them;
  # multistage needs l_x to be given (scenarios/cstr_multistage.yaml).
  constants: {l_x: 860.0, l_u: 80.0}

controller:
  type: nmpc
  period: 0.005         # do-mpc t_step [h]
  horizon: 0.1          # n_horizon 20 × t_step
  # RK4 steps per period (do-mpc: one Radau collocation element of degree 2). One step: the
  # closed loop is within 0.3 % of the range of two steps' and each solve costs half
  # (benchmarks/peer_dompc_cstr.py).
  substeps: 1
  cost:
    Q: [0.0, 1.0, 0.0, 0.0]           # lterm (C_b − 0.6)²
    P: [0.0, 1.0, 0.0, 0.0]           # mterm (C_b − 0.6)²
    x_ref: [0.0, 0.6, 0.0, 0.0]
    R: [1.0e-6, 1.0e-12]              # R must be positive definite: tiny, see the header
    u_ref: [30.0, -6000.0]

noise:
  type: none
