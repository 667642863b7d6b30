"""Pure-numpy truck models (Lee & Cheng eqs 1-23)."""
from .coordinates import COORDINATES_10DOF, COORDINATES_6DOF  # noqa: F401
from .forces import flange_force, generalized_forces  # noqa: F401
from .linear import MODEL_KINDS, TruckModel, build_model  # noqa: F401
