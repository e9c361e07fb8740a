"""The channel knows where the nodes are: the des engine hands it the topology's positions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from netsim.channel import Channel
from netsim.lab.engines.des import build_world
from netsim.lab.scenario import load_scenario
from netsim.trace import Trace
from netsim.validate import ConfigError


def test_static_positions_reach_the_channel() -> None:
    world = build_world(load_scenario("compare-grid"), 0, 0, Trace())
    # node 0 sits at (20, 20) and node 7 at (20, 10): the grid is 10 m apart
    assert world.channel.distance_m(0, 7, 123.0) == 10.0
    assert world.channel.distance_m(1, 24, 0.0) == pytest.approx(math.hypot(30.0, 40.0), rel=1e-15)


def test_mobile_positions_are_the_topologys_trajectories() -> None:
    scenario = load_scenario("des-rwp50")
    world = build_world(scenario, 1, 0, Trace())
    model = world.topology.model
    for t in (0.0, 37.5, 400.0):
        where = model.positions(t)[world.topology.replica]
        assert world.channel.distance_m(3, 9, t) == pytest.approx(float(np.linalg.norm(where[3] - where[9])))
    # who hears whom follows the same trajectories: a neighbour at a snapshot is within range there
    t = 0.0
    for v in world.topology.neighbors(3, t):
        assert world.channel.distance_m(3, v, t) <= scenario.section("topology")["range_m"]


def test_without_positions_a_distance_is_nan_and_bad_positions_are_refused() -> None:
    channel = Channel()
    assert math.isnan(channel.distance_m(0, 1, 0.0))
    with pytest.raises(ConfigError, match="positions must be a callable"):
        channel.set_positions(np.zeros((2, 2)))  # type: ignore[arg-type]
    world = build_world(load_scenario("paper-4node"), 0, 0, Trace())
    assert world.channel.positions is None or not math.isnan(world.channel.distance_m(0, 1, 0.0))
