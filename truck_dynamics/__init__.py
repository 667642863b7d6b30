"""truck_dynamics: hunting stability of a high-speed railway truck (Lee & Cheng).

The physics (``parameters``, ``model``, ``stability``, ``simulate``, ``studies``)
imports numpy and scipy only; ROS, MCAP and rerun live in ``ros`` and
``recording`` and only convert.
"""
from .parameters import TruckParameters, ParameterError  # noqa: F401

__version__ = "0.1.0"
