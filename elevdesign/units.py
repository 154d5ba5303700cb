"""Units carried in signal names (``x_m``, ``yaw_rad``, ``acc_floor_x_m_s2``...)."""

from __future__ import annotations

__all__ = ["unit_of", "UNIT_LABELS", "G_M_S2", "MG_M_S2"]

#: standard gravity, m/s^2
G_M_S2 = 9.80665
#: one milli-g in m/s^2 (DEFAULTS.md rounds it to 0.00981)
MG_M_S2 = G_M_S2 / 1000.0

#: name suffix -> readable unit
UNIT_LABELS: dict[str, str] = {"m_s2": "m/s^2", "rad_s": "rad/s", "m_s": "m/s", "rad": "rad",
                               "m": "m", "N": "N", "W": "W", "J": "J", "s": "s"}


def unit_of(name: str) -> str:
    """Unit suffix of a signal name, e.g. ``unit_of("acc_x1_m_s2") == "m_s2"``.

    Raises
    ------
    ValueError
        If the name carries no known unit suffix.
    """
    for suffix in UNIT_LABELS:  # longest first by construction of the table
        if name.endswith("_" + suffix):
            return suffix
    raise ValueError(f"signal name {name!r} carries no unit suffix ({', '.join(UNIT_LABELS)})")
