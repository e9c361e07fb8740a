"""Invalid mobility parameters fail at construction, naming the parameter."""

from __future__ import annotations

import math

import pytest

from mobility import (
    GaussMarkov,
    MarkovTopology,
    RandomWalk,
    RandomWaypoint,
    RangeTopology,
    SphereWalk,
    StaticPositions,
)

G = [[[0, 1]], [[1, 2]], [[2, 3]]]
P = [[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5]]
S = StaticPositions(n_nodes=4)

CASES = [
    ("range_m", lambda: RangeTopology(S, -5.0)),
    ("failure_p", lambda: RangeTopology(S, 0.1, failure_p=1.2)),
    ("snapshot_s", lambda: RangeTopology(S, 0.1, snapshot_s=0.0)),
    ("replica must be <", lambda: RangeTopology(S, 0.1, replica=3)),
    ("must be <= π", lambda: RangeTopology(SphereWalk(3), 4.0)),
    ("v_min <= v_max", lambda: RandomWaypoint(5, speed_mps=(50.0, 10.0))),
    ("v_min) must be > 0 for the steady-state start", lambda: RandomWaypoint(5, speed_mps=(0.0, 10.0))),
    ("p_min <= p_max", lambda: RandomWaypoint(5, pause_s=(2.0, 1.0))),
    ("pause_s[0]", lambda: RandomWaypoint(5, pause_s=-1.0)),
    ("area_m[1]", lambda: RandomWaypoint(5, area_m=(100.0, 0.0))),
    ("start must be", lambda: RandomWaypoint(5, start="stationary")),
    ("n_nodes", lambda: RandomWaypoint(0)),
    ("replicas", lambda: RandomWaypoint(5, replicas=0)),
    ("step_std_m", lambda: RandomWalk(5, step_std_m=-1.0)),
    ("step_s", lambda: RandomWalk(5, step_s=math.nan)),
    ("alpha", lambda: GaussMarkov(5, alpha=1.5)),
    ("step_std", lambda: SphereWalk(5, step_std=-0.1)),
    ("points", lambda: StaticPositions([[0.0, math.inf]])),
    ("transition[1] sums to 0.9", lambda: MarkovTopology(4, G, [[1, 0, 0], [0.5, 0.4, 0], [0, 0, 1]])),
    ("non-empty square matrix", lambda: MarkovTopology(4, G, [[0.5, 0.5]])),
    (
        "transition[0] has a negative entry",
        lambda: MarkovTopology(4, G, [[1.5, -0.5, 0], [0, 1, 0], [0, 0, 1]]),
    ),
    ("graphs[1][0] names node 99", lambda: MarkovTopology(4, [[[0, 1]], [[1, 99]], [[2, 3]]], P)),
    ("graphs[2][0] is a self-loop", lambda: MarkovTopology(4, [[[0, 1]], [[1, 2]], [[3, 3]]], P)),
    ("one graph per state", lambda: MarkovTopology(4, G[:2], P)),
    ("initial must be a probability vector", lambda: MarkovTopology(4, G, P, initial=[0.5, 0.6, 0.0])),
    ("dwell_s", lambda: MarkovTopology(4, G, P, dwell_s=-1.0)),
]


@pytest.mark.parametrize("field, build", CASES, ids=[f"{i}-{c[0]}" for i, c in enumerate(CASES)])
def test_invalid_parameter_is_named(field: str, build) -> None:
    with pytest.raises(ValueError) as info:
        build()
    assert field in str(info.value), str(info.value)
    assert "\n" not in str(info.value)
