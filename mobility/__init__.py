"""Where nodes are and who can hear whom: providers of the ``netsim.topology.Topology`` interface.

The static graph lives in the kernel (``netsim.topology.StaticTopology``) and is
re-exported here; position models and Markov switching join it behind the same
interface.
"""

from netsim.topology import StaticTopology, Topology

__all__ = ["StaticTopology", "Topology"]
