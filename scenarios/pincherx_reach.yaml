# The PincherX-100 reaching a point under EAMPC in task space, simulated at servo level
# (Yang 2021 §5.3, docs/algorithms.md §5 pincherx; Figs 5.7–5.9). No hardware needed:
#   rampc run scenarios/pincherx_reach.yaml               # add --rerun spawn for the 3D view
#   rampc figure sigma runs/pincherx_reach/<run> --out sigma.png     (σ_k, Fig 5.9)
# The same experiment on the real arm: scenarios/pincherx_reach_hw.yaml (backend dynamixel).
name: pincherx_reach
description: >
  PincherX-100, EAMPC in task space (x = gripper − target, u = gripper velocity):
  T = 0.75 s, Γ = 0.5, 10 prediction steps, 50 cycles, stop when every joint is within
  0.0012 rad of its target angle; four simulated XL430 servos (profile, lag, vibration,
  4096-tick encoders), goals from the least-motion velocity IK. Not guaranteed; unproven:
  (1) that l_x = 0.01/s, f_max = 2 mm/s bound the mismatch between the servo-level arm and
  the controller's integrator model (f ≡ 0), on which Lemmas 1–2 rest (certified only for
  the model); (2) Theorem 2's Assumption 1: uniform node sets break its recursion by
  γ_9 = 20.9 mm, and with Γ = 0.5 no terminal box meets (4.23) (one step must shrink by
  γ_9 + Tφ(NT) = 21.4 mm, |u|T is 4.5 mm; with Γ = 0.01 and per-step sets `rampc check`
  proves Assumption 1 for the model).
seed: 0
duration: 37.5         # 50 cycles of T = 0.75 s (§5.3); the stop rule ends the run earlier

plant:
  type: pincherx
  # Reference. The dissertation prints it as [35; 269.45] for a 3-D state: the two numbers
  # of the arm's vertical plane at waist = 0 — 35 mm forward of the waist axis and
  # 269.45 mm high (the .45 is its 89.45 mm base height; x3's range is (54.45, 389.45)) —
  # with the lateral coordinate, which a planar reach leaves at 0, dropped. Completed:
  # p_ref = (35, 0, 269.45) mm in base_link. Reachable within the URDF limits; the joint
  # angles nearest the start are q* ≈ (0, −1.509, 0.199, 0.963) rad: upper arm leaning back,
  # forearm and gripper pointing up and forward (the smallest singular value of J there
  # is 35 mm/rad, the waist's lever: no singularity).
  target: [35.0, 0.0, 269.45]
  # Start (the dissertation prints none): joint angles 40–41 mm from the target along
  # each axis (FK(q0) − p_ref = (39.2, −40.6, −40.2) mm) — a diagonal, so the saturated
  # first part of the reach is a straight line — and inside the tightened workspace below.
  q0: [-0.5, -1.3, 0.35, 1.0]
  # |u_i| ≤ 6 mm/s. The tightening of docs/algorithms.md §4 over N = 10 steps with T = 0.75, Γ = 0.5
  # shrinks the workspace by ε_10 ≈ 12.7 (f_max + max‖u‖∞) mm; the target sits 120 mm
  # below the box's top (389.45), so f_max + u_max must stay below ~9.4 mm/s.
  u_max: [6.0, 6.0, 6.0]
  joint_limits: urdf     # Table 5.3 except the wrist, −100..123° (the servos' own limits)
  omega_max: 6.28        # rad/s (§5.3)
  max_step: 0.3          # rad per cycle, largest joint goal change
  stop_tolerance: 0.0012 # rad (§5.3)
  posture_gain: 1.0      # the null-space (gripper pitch) error toward q* is removed each cycle

controller:
  type: eampc
  horizon: 7.5          # N·T: 10 prediction steps (§5.3)
  T: 0.75               # T [s] (§5.3)
  Gamma: 0.5            # Γ (§5.3)
  # The dissertation prints no weights ("the shortest path"): an isotropic cost keeps the
  # unsaturated part of the path straight; R = 0.1 makes the last approach nearly deadbeat
  # (the stop rule needs the joints on their target ticks).
  cost:
    Q: [1.0, 1.0, 1.0]
    R: [0.1, 0.1, 0.1]
    P: [1.0, 1.0, 1.0]
  stage_cost: sum       # (4.9) as printed
  # f ≡ 0 in the model; l_x and f_max are the budget for the mismatch σ_k estimates
  # (servo lag, vibration, quantisation): Tφ(T) = 0.068, Λ = 3.09, ε_10 = 105.0 mm ((4.21)
  # as printed), so X̄ = {x1, x2 ∈ (−195, 195), x3 ∈ (159.4, 284.4)} mm (absolute) at every node.
  l_x: 0.01             # 1/s
  f_max: 2.0            # mm/s
  norm: inf
  tightening: theory    # (4.21) as printed
  node_sets: uniform
  terminal_set: tightened
  # The mp-QP (θ = (x, σ) ∈ R⁶, 30 inputs) decouples per axis (B = I, diagonal Q, R, P,
  # per-axis boxes): rampc finds that from the matrices and builds three partitions of
  # θ_i = (x_i, σ_i) ∈ R², 21 regions each (their product has 9261), complete, in ~0.1 s.
  # Every update is explicit; DAQP would solve the same QP only outside the parameter box.
  solver: auto
  explicit:
    x_box: {lower: [-60.0, -60.0, -60.0], upper: [60.0, 60.0, 60.0]}
    sigma_box: {lower: [-5.0, -5.0, -5.0], upper: [5.0, 5.0, 5.0]}
    samples: 2000

noise:
  type: none            # the encoders' quantisation is the measurement error

backend:
  type: pincherx_sim
  profile_velocity: 60      # ≈ 1.44 rad/s
  profile_acceleration: 20  # ≈ 7.5 rad/s²
  lag: 0.02                 # s
  vibration: [0.008, 0.01, 0.01, 0.008]   # rad at t = 0, decaying (servo vibration, §5.3)
  vibration_hz: [7.3, 9.1, 6.7, 11.3]
  vibration_decay: 1.5      # s
  quantize_goals: true
