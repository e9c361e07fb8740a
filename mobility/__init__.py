"""Where nodes are and who can hear whom: providers of the ``netsim.topology.Topology`` interface.

Position models (all replicas at once): ``StaticPositions``, ``RandomWaypoint``,
``RandomWalk``, ``SphereWalk``, ``GaussMarkov``, ``WaypointTrace``. Topology
providers: ``RangeTopology`` (unit disk + i.i.d. link failure per snapshot),
``MarkovTopology`` (the paper's Markov graph switching) and the kernel's
``StaticTopology``. Trace files: ns-2 ``setdest`` and BonnMotion ``.movements``.
"""

from mobility.connectivity import RangeTopology, Snapshot, edge_set_id
from mobility.formulas import (
    mean_leg_length,
    rwp_mean_speed,
    rwp_pause_probability,
    unit_square_expected_degree,
)
from mobility.markov import MarkovTopology, TheoremWarning, check_transition, stationary_distribution
from mobility.positions import PositionModel, StaticPositions
from mobility.tracefiles import WaypointTrace, read_bonnmotion, read_ns2, write_bonnmotion, write_ns2
from mobility.walks import GaussMarkov, RandomWalk, SphereWalk
from mobility.waypoint import RandomWaypoint
from netsim.topology import StaticTopology, Topology

__all__ = [
    "GaussMarkov",
    "MarkovTopology",
    "PositionModel",
    "RandomWalk",
    "RandomWaypoint",
    "RangeTopology",
    "Snapshot",
    "SphereWalk",
    "StaticPositions",
    "StaticTopology",
    "TheoremWarning",
    "Topology",
    "WaypointTrace",
    "check_transition",
    "edge_set_id",
    "mean_leg_length",
    "read_bonnmotion",
    "read_ns2",
    "rwp_mean_speed",
    "rwp_pause_probability",
    "stationary_distribution",
    "unit_square_expected_degree",
    "write_bonnmotion",
    "write_ns2",
]
