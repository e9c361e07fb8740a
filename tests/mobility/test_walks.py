"""Random walks (rectangle, sphere) and Gauss–Markov."""

from __future__ import annotations

import math

import numpy as np

from mobility import GaussMarkov, RandomWalk, RangeTopology, SphereWalk
from mobility.walks import reflect


def test_reflection_folds_into_the_box() -> None:
    size = np.array([10.0, 5.0])
    x = np.array([[-1.0, 6.0], [21.0, -11.0], [3.0, 2.0]])
    np.testing.assert_allclose(reflect(x, size), [[1.0, 4.0], [1.0, 1.0], [3.0, 2.0]])


def test_random_walk_steps_have_the_given_std_away_from_walls() -> None:
    m = RandomWalk(400, area_m=(1e6, 1e6), step_std_m=2.0, replicas=5, seed=1)
    steps = np.diff(m.sample_steps(50), axis=0).reshape(-1, 2)
    n = steps.size
    # sample variance of N(0, 4): SE = 4·√(2/n)
    assert abs(steps.var() - 4.0) < 5 * 4.0 * math.sqrt(2 / n)
    walled = RandomWalk(50, area_m=(10.0, 10.0), step_std_m=5.0, seed=2).sample(np.linspace(0, 100, 333))
    assert walled.min() >= 0 and walled.max() <= 10.0


def test_sphere_walk_stays_on_the_sphere() -> None:
    m = SphereWalk(30, step_std=0.3, replicas=4, seed=3)
    for t in np.linspace(0, 200, 401):
        p = m.positions(float(t))
        assert np.abs(np.linalg.norm(p, axis=-1) - 1).max() < 1e-12


def test_geodesic_neighbours_match_brute_force() -> None:
    m = SphereWalk(60, step_std=0.2, replicas=3, seed=4)
    d = 0.4  # radians
    for replica in range(3):
        top = RangeTopology(m, d, replica=replica, snapshot_s=1.0)
        for t in (0.0, 7.0, 19.0):
            p = m.positions(t)[replica]
            geodesic = np.arccos(np.clip(p @ p.T, -1, 1))
            brute = np.argwhere(np.triu(geodesic <= d, 1))
            np.testing.assert_array_equal(top.edges(t), brute)
            for u in (0, 17, 59):
                assert top.neighbors(u, t) == tuple(np.flatnonzero((geodesic[u] <= d) & (np.arange(60) != u)))


def test_gauss_markov_stays_inside_and_keeps_its_mean_speed() -> None:
    m = GaussMarkov(
        200, area_m=(500.0, 300.0), alpha=0.8, mean_speed_mps=8.0, speed_std_mps=2.0, replicas=4, seed=5
    )
    path = m.sample_steps(400)
    assert path.min() >= 0 and path[..., 0].max() <= 500 and path[..., 1].max() <= 300
    speeds = np.linalg.norm(np.diff(path, axis=0), axis=-1)[50:]  # after the AR(1) transient
    # reflection shortens a step only when it hits a wall; the AR(1) mean is s̄ = 8 m/s
    assert abs(np.median(speeds) - 8.0) < 0.3
    memoryless = GaussMarkov(10, alpha=0.0, mean_speed_mps=3.0, speed_std_mps=0.0, direction_std_rad=0.0)
    steps = np.linalg.norm(np.diff(memoryless.sample_steps(5), axis=0), axis=-1)
    assert np.allclose(steps[steps > 0], 3.0)
