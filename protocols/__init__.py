"""What runs on a node: applications built on the netsim kernel's ``Application`` interface."""

from protocols.beacon import Beacon

__all__ = ["Beacon"]
