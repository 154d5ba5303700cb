"""Simulation: rail excitations (pulses, steps, random rides), the exact batched open-loop
simulator, the closed loop with a sampled controller, and the result object.
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "excitation": ['Excitation', 'time_grid', 'pulse', 'step', 'ride', 'counterweight_pass',
                   'excitation_for',
                   'pulse_energy_mm2_s'],
    "rail_profile": ['PowerLawPSD', 'RailProfile', 'synthesize_profile'],
    "simulator": ['simulate'],
    "closed_loop": ['simulate_closed_loop'],
    "controller": ['Controller'],
    "results": ['SimulationResult'],
    "reference": ['simulate_solve_ivp'],
})
