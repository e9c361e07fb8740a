"""Theory: Lemma ss-var's steady state, dense Kronecker form vs the matrix-free solver.

Random sparse mode graphs on n_b + 1 nodes (node 0 the reference, each graph
disconnected, their union connected), a random ergodic P with p_ii > 0, N(0.001, 1e-4)
noise on every edge. (a) N = 16 modes, n_b = 20 (6 400 unknowns): both solvers, each
including its ρ(𝒟_b); (b) the matrix-free solver alone at N = 64, n_b = 100 (640 000
unknowns; the dense 𝒟_b would take 3.3 TB). Last line: ``ratio: <matrix-free ÷ dense time>``
at (a) (target ≤ 0.01).
"""

from __future__ import annotations

import time

import numpy as np

from analysis import theory


def case(N: int, nb: int, seed: int) -> theory.JumpLinearSystem:
    g = np.random.default_rng(seed)
    n = nb + 1
    graphs = [np.argwhere(np.triu(g.random((n, n)) < 1.5 / n, 1)).tolist() for _ in range(N)]
    for u in range(1, n):  # a path 0–1–…–n_b spread over the modes keeps the union connected
        graphs[int(g.integers(N))].append([u - 1, u])
    P = g.random((N, N)) * (g.random((N, N)) < 0.3) + np.eye(N)
    P /= P.sum(axis=1, keepdims=True)
    return theory.build(graphs, P, [0], n, 1e-4, noise_mean=0.001)


def timed(system: theory.JumpLinearSystem, method: str) -> tuple[float, theory.SteadyState]:
    t0 = time.perf_counter()
    result = system.steady_state(method)
    return time.perf_counter() - t0, result


def main() -> None:
    small = case(16, 20, seed=1)
    assert theory.conditions(small.graphs, small.P, [0], small.n_nodes).holds
    t_free, free = timed(small, "matrix_free")
    t_dense, dense = timed(small, "dense")
    Qd, Qf = dense.correlation.to_numpy(), free.correlation.to_numpy()
    diff = np.abs(Qd - Qf).max() / np.abs(Qd).max()
    print(f"(a) N=16, n_b=20: rho = {dense.rho:.6f} (dense) / {free.rho:.6f} (matrix-free)")
    print(f"    dense {t_dense:.3f} s, matrix-free {t_free:.4f} s, max |ΔQ|/max|Q| = {diff:.2e}")
    big = case(64, 100, seed=2)
    t_big, res = timed(big, "matrix_free")
    print(f"(b) N=64, n_b=100: matrix-free {t_big:.2f} s, rho = {res.rho:.6f}, residual = {res.residual:.2e}")
    print(f"ratio: {t_free / t_dense:.5f}")


if __name__ == "__main__":
    main()
