"""MCAP recording and reading in the rosbag2 layout (no physics here).

See :mod:`truck_dynamics.recording.mcap_io`; this package re-exports its public names.
"""
from .mcap_io import *  # noqa: F401,F403
from .mcap_io import __all__  # noqa: F401
