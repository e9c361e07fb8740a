"""clocknet's emulator kernel: drifting clocks, nodes on local time, a lossy channel, traces."""

from netsim.channel import BROADCAST, Channel, Message
from netsim.clock import Clock, Drift
from netsim.delay import (
    ConstantDelay,
    DelayModel,
    ExponentialDelay,
    GammaDelay,
    TruncatedNormalDelay,
    UniformDelay,
)
from netsim.loss import BernoulliLoss, GilbertElliottLoss, LossModel, NoLoss
from netsim.node import Application, Node, NodeInfo, Timer
from netsim.topology import StaticTopology, Topology
from netsim.trace import SCHEMAS, Trace, read_parquet
from netsim.validate import ConfigError
from netsim.world import World

__version__ = "0.1.0"

__all__ = [
    "BROADCAST",
    "Application",
    "BernoulliLoss",
    "Channel",
    "Clock",
    "ConfigError",
    "ConstantDelay",
    "DelayModel",
    "Drift",
    "ExponentialDelay",
    "GammaDelay",
    "GilbertElliottLoss",
    "LossModel",
    "Message",
    "NoLoss",
    "Node",
    "NodeInfo",
    "SCHEMAS",
    "StaticTopology",
    "Timer",
    "Topology",
    "Trace",
    "TruncatedNormalDelay",
    "UniformDelay",
    "World",
    "read_parquet",
]

# composition layer (imports protocols/mobility lazily): the one call users need
from netsim.engines import Results, run  # noqa: E402
from netsim.scenario import Scenario, builtin_scenarios, load_scenario  # noqa: E402
from protocols.registry import protocols, register_protocol  # noqa: E402

__all__ += [
    "Results",
    "Scenario",
    "builtin_scenarios",
    "load_scenario",
    "protocols",
    "register_protocol",
    "run",
]
