# Tube MPC (Mayne, Seron, Raković 2005) on the short-period aircraft with HARD tightened
# constraints: Yang (2021) §2.3 case (a) (Fig 2.3: plant, x0, cost, horizon, Δ = a·[1, 1]ᵀ
# sin(0.4πt)) with the amplitude halved, a = 0.5 instead of 1.
#
# Why a = 0.5: with the LQR gain K = [4.077, 5.532] and the octagon W̄ ⊇ W (w_directions: 4),
# the mRPI outer bound Z scales with θ = a√2. At the dissertation's a = 1 (θ = √2) the sets
# are non-empty but thin (X ⊖ Z = ±[0.364, 0.624], U ⊖ KZ = ±0.063) and no nominal plan from
# x0 = [1, 1] exists, so hard tube MPC is refused at validation (aircraft_tube_soft.yaml is
# that case, softened); from x0 = [1, 1] the hard problem is feasible for a ≤ 0.6, not for
# a = 0.7. a = 0.5 (θ = 0.7071) keeps a margin: W̄ ⊆ {|w| ≤ [0.0702, 0.0695]} per δ, Z spans
# ±[0.818, 0.688], KZ ±0.969, X ⊖ Z = ±[1.182, 1.312], U ⊖ KZ = ±1.031. The box X ⊖ Z is
# not control invariant (at its corners ±(1.182, 1.312) the best v ∈ U ⊖ KZ misses it by
# 0.093), so z_N is also kept in O_∞, the maximal positively invariant set of A_d + B_d K in
# (X ⊖ Z) ∩ {|Kz| ≤ 1.031} (terminal_invariant: mpi, the default with hard constraints; 4
# facets, certified invariant by LPs at its vertices, margin 0.051). The tube then
# guarantees recursive feasibility, x(kδ) ∈ z_k ⊕ Z ⊆ X and u ∈ U at every update
# (tests/test_tube.py also checks the dense true trajectory, which the guarantee does not
# cover between samples). The closed loop from x0 is the same as without O_∞ (total cost
# 3.868 either way: the terminal rows are never active).
name: aircraft_tube
description: >
  Short-period aircraft, tube MPC (hard), Δ = 0.5 [1, 1]ᵀ sin(0.4πt), 10 s
  (Fig 2.3 setting).
seed: 0
duration: 10.0

plant:
  type: aircraft
  x0: [1.0, 1.0]      # as aircraft_nmpc.yaml (the dissertation prints no initial state)

controller:
  type: tube
  horizon: 1.5        # T [s]
  period: 0.1         # δ [s]  -> N = 15 held inputs
  cost:
    Q: [1.0, 1.0]     # L = xᵀx + 0.01 u²
    R: [0.01]
    P: [1.0, 1.0]     # V_f = xᵀx
  terminal_set: X     # X_f = X
  # Assumption 1 for Δ(t, x) = a [1, 1]ᵀ sin(ωt), a = 0.5, ω = 0.4π (state-independent):
  #   l_Δ = 0, l_t = a√2·ω = 0.88857659…, b_Δ = a√2 = 0.70710678…, l_Δt = 0, b_Δt = a√2·ω,
  #   l_Δx = b_Δx = 0 (rounded up so they stay bounds). Then Ω = B(θ), θ = 0.70710679.
  uncertainty:
    l_delta: 0.0
    l_t: 0.8885766
    b_delta: 0.70710679
    l_delta_t: 0.0
    b_delta_t: 0.8885766
    l_delta_x: 0.0
    b_delta_x: 0.0
  feedback: lqr       # K: LQR of this cost on the exact ZOH discretisation at δ
  epsilon: 1.0e-3     # RKKM accuracy: Z ⊆ F_∞ ⊕ B_∞(ε)
  w_directions: 4     # W̄: the octagon ⊇ W (2 = its bounding box: KZ 20 % larger)
  constraints: hard  # validation checks the tightened sets are non-empty and x0 feasible

disturbance:
  type: sinusoid
  amplitude: [0.5, 0.5]
  frequency: 0.2      # Hz: sin(2π·0.2·t) = sin(0.4πt)

noise:
  type: none          # Lemma 1 assumes exact measurements

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
