"""Coordinate names and index maps (the paper's nomenclature)."""

#: 10-DOF generalised coordinates, eqs (1)-(6).
COORDINATES_10DOF = ("y1", "z1", "phi1", "psi1", "y2", "z2", "phi2", "psi2", "y_t", "psi_t")
#: 6-DOF generalised coordinates, eqs (1), (2), (22), (23).
COORDINATES_6DOF = ("y1", "psi1", "y2", "psi2", "y_t", "psi_t")
#: Units of the coordinates (rates: the same per second).
UNITS = {"y": "m", "z": "m", "phi": "rad", "psi": "rad"}


def unit_of(name: str) -> str:
    """SI unit of a coordinate name such as ``psi_t`` or ``z1``."""
    return UNITS[name.rstrip("12").split("_")[0]]
