"""Analysis of otmfrac results: energy balance, Banthia fracture energy, crack speed, figures.

Every function takes an xarray Dataset shaped like an otmfrac result file (see SPEC "Result
files"); the definitions and formulas are in docs/analysis.md. `figures` imports matplotlib and
is loaded only when asked for (``from otmfrac.analysis import figures``).
"""
from .banthia import (banthia_energy, banthia_table, beam_parameters, bending_load, generalised_inertial_load,
                      midspan_acceleration)
from .crack import (crack_front, crack_speed, first_contact_time, front_arrival_time, initial_crack_speed,
                    initiation_time, mean_crack_speed)
from .energy import energy_balance
from .forces import hammer_impulse_check, peak
from .summary import SUMMARY_UNITS, summary_row

__all__ = [
    "banthia_energy", "banthia_table", "beam_parameters", "bending_load", "generalised_inertial_load",
    "midspan_acceleration", "crack_front", "crack_speed", "first_contact_time", "front_arrival_time",
    "initial_crack_speed", "initiation_time", "mean_crack_speed", "energy_balance", "hammer_impulse_check",
    "peak", "SUMMARY_UNITS", "summary_row",
]
