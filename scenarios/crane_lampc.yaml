# LAMPC on the overhead crane under measurement noise: the simulation of Yang (2021) §3.5
# (Figs 3.3–3.5; docs/algorithms.md §3, §5 crane). Self-triggered: the controller picks every next sample.
name: crane_lampc
description: >
  Overhead crane, Lebesgue-approximation MPC with self-triggered sampling, noise ‖ω‖ ≤ 0.05,
  L = ‖f‖(‖x‖ + ‖u‖ + 1), V_f = 5‖x‖, |u| ≤ 0.5, from a 1 m offset with a 0.2 rad swing.
seed: 0
# The transient lasts about 4–5 s; 10 s also shows where V(x̄(t_k)) stops decreasing.
duration: 10.0

plant:
  type: crane
  # The dissertation prints no initial state. A 1 m trolley offset with a 0.2 rad (11°)
  # load swing at rest: the crane task (move the load, damp the swing) and a transient in
  # every state, well inside X.
  x0: [1.0, 0.0, 0.2, 0.0]
  # X (a choice, the dissertation prints only |u| ≤ 0.5; see rampc_cli/plants/crane.py):
  # rail ±2 m, trolley ≤ 1 m/s, swing ≤ 0.6 rad, swing rate ≤ 2 rad/s.
  x_max: [2.0, 1.0, 0.6, 2.0]
  u_max: [0.5]
  # L_f = 9.8248 (exact, analytic over X × U: max ‖∂f/∂x‖₂, see the plant's docstring).

controller:
  type: lampc
  # ρ = 0.9 (the largest round value in (0, 1)): with this cost ρL/‖f‖ = ρ(‖x‖ + ‖u‖ + 1),
  # so Δt_i = log(1 + ρ(‖x‖ + ‖u‖ + 1))/L_f ∈ [log(1.9)/L_f, 0.166 s] = [0.0653 s, 0.166 s]
  # over X × U: long far from the origin, shortest at rest. A larger ρ means longer
  # intervals and fewer samples (and a coarser LAM: it is explicit Euler with step Δt_i).
  rho: 0.9
  # δ of (3.14) only floors Δt (Zeno exclusion, Δt ≥ log(1 + δ)/L_f = 1.0e-4 s); with
  # this cost ρL/‖f‖ ≥ ρ ≫ δ, so the floor never binds. Small, as (3.14) asks.
  threshold_floor: 1.0e-3
  # N = 15 LAM steps: T_k ≈ 1.0–1.8 s, half to one swing period (2π/√g ≈ 2 s), enough
  # for the terminal cost to pull the trolley home; solves stay a few ms (benchmark).
  # Longer horizons (20, 30) gave no lower closed-loop cost on this run and slower solves.
  N: 15
  cost:
    type: flow_norm       # L = ‖f(x,u)‖(‖x‖ + ‖u‖ + 1), V_f = 5‖x‖ (§3.5)
    terminal_weight: 5.0
  noise_bound: 0.05       # σ (3.2): the controller knows the noise bound, not the noise
  # Tightening (3.12). The theory values for this X × U (computed by the controller,
  # logged on /lampc/tightening) are ε = 4.85, L_s = 1.62: X_1 = X ⊖ B(2ε) is already
  # empty. Even the noise term alone, ε ≥ σ(1 + ρ) = 0.095 with L_s = 0, would empty X_6
  # (r_6 = 0.665 > the swing bound 0.6). So no (3.12) tightening that is a guarantee
  # exists for this experiment (the dissertation prints no state constraints at all).
  # We keep (3.12)'s
  # shape with a small heuristic back-off (ε = 0.01, L_s = 0.02: r_1 = 0.02 … r_15 = 0.18)
  # and report the state constraint violations of the run (none).
  tightening: {type: given, epsilon: 0.01, L_s: 0.02}
  terminal_set: tightened # X_f = X ⊖ B(r_N), the largest box (3.9) allows
  # h for the warm-start tail (3.11): saturated LQR of the linearisation at 0.
  terminal_law: {type: lqr, Q: [1.0, 1.0, 1.0, 1.0], R: [1.0]}
  # ε_s of the smooth norms √(‖z‖² + ε_s²) − ε_s, = σ: below the noise level x̄ cannot
  # resolve x anyway, and the smooth norm is within ε_s of the exact one. Measured on
  # this scenario: ε_s = 1e-3 gives 8 IPOPT failures (iteration limit on the kink of |u|)
  # and ∫ℓ = 6.13; 1e-2: none, 6.21; 0.05: none, 5.94 (less noise-driven input chatter).
  smoothing: 0.05
  max_iter: 200

noise:
  type: uniform_ball
  radius: 0.05            # ‖ω(t_k)‖ ≤ 0.05 (§3.5)

backend:
  type: sim
  method: DOP853
  rtol: 1.0e-8
  atol: 1.0e-10
