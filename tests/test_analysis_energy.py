"""Energy balance recomputed from synthetic terms with a known residual."""
import numpy as np
import pytest

try:
    import analysis_fixtures as fx
except ImportError:  # tests/ imported as a package
    from tests import analysis_fixtures as fx

from otmfrac.analysis.energy import energy_balance
from otmfrac.analysis._common import MissingResultError


def test_balanced_terms_give_zero_residual():
    ds = fx.make_result()
    eb = energy_balance(ds)
    # the fixture defines K as exactly what the balance leaves, so only round-off remains:
    # terms are O(400 J) and float64 sums of six of them err by ~1e-13 J, i.e. ~1e-15 relative
    assert np.max(eb["residual"].values) < 1e-12
    assert eb["total"].attrs["units"] == "J"
    assert eb["residual"].attrs["units"] == "1"
    # the recomputed residual matches the energy_error stored with the same definition
    np.testing.assert_allclose(eb["residual"].values, ds["energy_error"].values, atol=1e-12)


def test_perturbation_shows_as_residual():
    delta = 2.5  # J added to the strain energy from 0.4 ms on
    ds = fx.make_result(energy_perturbation=delta, perturbation_start=0.4e-3)
    eb = energy_balance(ds)
    t = eb["time"].values
    largest = float(eb["largest_energy"])
    # before the perturbation the balance closes; after it the total is off by exactly delta,
    # normalised by the largest term (the hammer's ~420 J kinetic energy); 1e-12 is round-off
    assert np.max(eb["residual"].values[t < 0.4e-3]) < 1e-12
    np.testing.assert_allclose(eb["total_change"].values[t >= 0.4e-3], delta, atol=1e-10)
    np.testing.assert_allclose(eb["residual"].values[t >= 0.4e-3], delta / largest, rtol=1e-9)
    expected_largest = float(np.max(ds["rigid_kinetic_energy"].values))
    assert largest == pytest.approx(expected_largest, rel=1e-12)
    # and the kernel's stored energy_error (same definition) agrees
    np.testing.assert_allclose(eb["residual"].values, ds["energy_error"].values, atol=1e-12)


def test_missing_contact_energy_is_zero_but_missing_kinetic_is_an_error():
    ds = fx.make_result().drop_vars("contact_energy")
    eb = energy_balance(ds)
    # the fixture stores no contact dashpots' work either (an undamped scene)
    assert eb.attrs["missing_terms_taken_as_zero"].split(", ") == ["contact_energy", "contact_dissipation"]
    assert np.all(eb["contact_energy"].values == 0)
    # dropping the contact term unbalances the sum by exactly that term
    expected = -fx.make_result()["contact_energy"].values
    np.testing.assert_allclose(eb["total_change"].values, expected - expected[0], atol=1e-10)
    with pytest.raises(MissingResultError, match="'kinetic_energy' is needed"):
        energy_balance(fx.make_result().drop_vars("kinetic_energy"))
