"""The MPI set (Gilbert–Tan) and the vertex-LP control-invariance certificate against
independent truth: simulated trajectories and a brute-force grid over the input."""

import numpy as np
import pytest

from rampc_cli.solvers.positive_invariance import Polytope, invariance_margins, mpi_set

A_K = np.array([[0.9, 0.6], [-0.3, 0.7]])  # Schur (|λ| ≈ 0.87), rotates: O_∞ ⊊ C


def test_mpi_set_is_exactly_the_points_whose_trajectory_stays_in_C():
    C = Polytope.box([-1.0, -1.0], [1.0, 1.0])
    O = mpi_set(A_K, C)
    assert O.steps > 0 and len(O.P.h) > 4  # the box itself is not invariant here
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, size=(4000, 2))
    inside = np.all(pts @ O.P.H.T <= O.P.h + 1e-9, axis=1)
    stays = np.ones(len(pts), bool)
    x = pts.copy()
    for _ in range(300):  # the truth: simulate, no LP
        stays &= np.all(np.abs(x) <= 1.0 + 1e-12, axis=1)
        x = x @ A_K.T
    slack = np.min(O.P.h - pts @ O.P.H.T, axis=1)
    decided = np.abs(slack) > 1e-7
    assert np.array_equal(inside[decided], stays[decided])
    assert 0.2 < inside.mean() < 0.99


def test_invariance_margin_matches_a_brute_force_input_grid():
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]])
    P = Polytope.box([-1.0, -1.0], [1.0, 1.0])
    V, m = invariance_margins(A, B, P, [-0.5], [0.5])
    vs = np.linspace(-0.5, 0.5, 20001)
    for z, mz in zip(V, m):
        nxt = (A @ z)[None, :] + vs[:, None] * B[:, 0][None, :]
        brute = np.max(np.min(P.h[None, :] - nxt @ P.H.T, axis=1))
        assert mz == pytest.approx(brute, abs=1e-4)
    assert m.min() < 0  # at (1, 1) x1 grows by 0.1 whatever v does
