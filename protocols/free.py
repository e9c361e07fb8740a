"""The free-running clock: the baseline every protocol is compared with.

The logical clock is the hardware clock, L_u = τ_u, so the time error is
τ_u(t) − t = (α_u − 1)t + β_u exactly on a fixed clock (under drift, the clock's own
piecewise-linear law). It sends nothing.
"""

from __future__ import annotations

from netsim.node import Application, NodeInfo

__all__ = ["Free"]


class Free(Application):
    """Free-running clock: no messages, L_u = τ_u (s)."""

    def __init__(self, info: NodeInfo) -> None:
        self.info = info

    def logical_time(self, local_s: float) -> float:
        return local_s
