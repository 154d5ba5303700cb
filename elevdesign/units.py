"""Physical constants for unit conversion at input/output (SI inside everywhere).

The unit of each signal is part of its identity (:mod:`elevdesign.model.signals`).
"""

from __future__ import annotations

__all__ = ["G_M_S2", "MG_M_S2"]

#: standard gravity, m/s^2
G_M_S2 = 9.80665
#: one milli-g in m/s^2 (DEFAULTS.md rounds it to 0.00981)
MG_M_S2 = G_M_S2 / 1000.0
