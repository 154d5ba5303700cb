"""Numbers quoted from Ren, Li, Ru and Niu (2024), for comparison only.

Source: Y. Ren, R. Li, X. Ru, Y. Niu, "Suppression of horizontal vibrations in high-speed
elevators using active shock absorber to assist traditional damping systems", Journal of
Intelligent Manufacturing and Special Equipment (2024), doi:10.1108/JIMSE-09-2023-0006,
CC BY 4.0. Table 2 ("Comparison of vibration reduction between traditional and active
shock absorbers") and the abstract. Units as printed: displacements in m, angles
labelled "deg" (doubtful, see docs/MODEL.md); IAE as printed (unit not stated).
"""

from __future__ import annotations

__all__ = ["PAPER_TABLE2", "PAPER_ABSTRACT_CLAIMS", "PAPER_SECTION_4_4"]

#: quantity -> (traditional max, traditional IAE, active max, active IAE,
#:              improvement max %, improvement IAE %), as printed in Table 2
PAPER_TABLE2: dict[str, tuple[float, float, float, float, float, float]] = {
    "x": (0.0044, 0.0071, 0.0034, 0.0034, -22.7, -52.1),
    "y": (0.0128, 0.0589, 0.0073, 0.013, -42.9, -77.9),
    "yaw": (0.0012, 0.0035, 0.0012, 0.0030, 0.0, -14.3),
    "pitch": (0.0013, 0.0012, 0.0009, 0.0023, -30.7, 91.7),
    "tilt": (0.0039, 0.0146, 0.0026, 0.0033, -33.3, -77.4),
}

#: the abstract's headline claims (active versus passive), %
PAPER_ABSTRACT_CLAIMS = {"displacement_pct": -60.0, "peak_acceleration_pct": -50.0,
                         "oscillation_time_pct": -200.0 / 3.0}

#: Section 4.4 statements on the sweeps with the active shoe (Figs 11-12)
PAPER_SECTION_4_4 = {
    "passive_max_x_range_m": (3.5e-3, 5.5e-3),
    "active_max_x_range_m": (2.6e-3, 3.4e-3),
    "active_acc_x_reduction_pct_at_least": 50.0,
    "active_iae_x_reduction_pct_range": (75.0, 90.0),
    "active_y_max_acc_reduction_pct": 20.0,
    "active_iae_y_reduction_pct_at_least": 75.0,
}
