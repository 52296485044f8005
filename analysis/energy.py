"""Energy balance of a run, recomputed from the stored energy terms.

Conservation for the beam + rigid bodies reads

    E(t) = K(t) + K_rigid(t) + U(t) + U_contact(t) + D(t) + D_contact(t) + D_remap(t) - W_ext(t) = E(0)

with K the kinetic energy of the deformable bodies, K_rigid that of the rigid bodies, U the
strain energy of the intact material, U_contact the energy in the contact penalty springs, D the
energy dissipated by failed material points (eigen-erosion), D_contact the work done against the
contact dashpots (zero unless the scene damps its contact), D_remap the kinetic energy that the
momentum transfer of the re-lumped nodal masses removed (a numerical loss of the scheme) and W_ext
the work of gravity and of prescribed motions. The residual is normalised by the largest energy in play over the whole run,

    r(t) = |E(t) - E(0)| / max_s max_i |term_i(s)|,

The runner's `energy_error` divides by the largest energy so far (max over s <= t) instead;
the two agree from the time the largest term peaks, and at the end of every run.
"""
from __future__ import annotations

import numpy as np
import xarray as xr

from otmfrac.variables import ENERGY_TERMS, OPTIONAL_ENERGY_TERMS

from ._common import MissingResultError, data_array, times, values

# term name -> sign with which it enters the total (the order of the report), from the registry
TERMS = ENERGY_TERMS
OPTIONAL_TERMS = OPTIONAL_ENERGY_TERMS


def energy_balance(ds: xr.Dataset) -> xr.Dataset:
    """Every energy term (J), `total` (J), `total_change` = total - total at the first sample (J),
    `largest_energy` (J, scalar: max over time of the largest |term|) and `residual`
    (1: |total_change| / largest_energy), all on the result's time axis.

    Raises MissingResultError naming any required term that is absent; an absent contact_energy
    is taken as zero and recorded in the attribute `missing_terms_taken_as_zero`.
    """
    t = times(ds)
    if t.size == 0:
        raise ValueError("result dataset has an empty 'time' axis; no energy balance can be formed")
    out = xr.Dataset()
    total = np.zeros_like(t)
    largest = 0.0
    zeroed = []
    for name, sign in TERMS.items():
        if name not in ds.variables and name in OPTIONAL_TERMS:
            series = np.zeros_like(t)
            zeroed.append(name)
        else:
            try:
                series = values(ds, name)
            except MissingResultError as exc:
                raise MissingResultError(f"energy_balance: {exc}") from None
        out[name] = data_array(name, series, t)
        total = total + sign * series
        largest = max(largest, float(np.nanmax(np.abs(series))) if np.any(np.isfinite(series)) else 0.0)
    change = total - total[0]
    out["total"] = data_array("total", total, t, "J",
                              "K + K_rigid + U + U_contact + D + D_contact + D_remap - W_ext")
    out["total_change"] = data_array("total_change", change, t, "J", "change of the total since the first sample")
    out["largest_energy"] = xr.DataArray(largest, attrs={
        "units": "J", "long_name": "max over time of the largest absolute energy term"})
    # a run where nothing moves has no scale to normalise by; its residual is 0 only if the
    # total did not change, otherwise the imbalance is unbounded relative to nothing
    if largest > 0:
        residual = np.abs(change) / largest
    else:
        residual = np.where(change == 0, 0.0, np.inf)
    out["residual"] = data_array("residual", residual, t, "1",
                                 "|total - total(t0)| over the largest energy in play")
    out.attrs["missing_terms_taken_as_zero"] = ", ".join(zeroed)
    return out
