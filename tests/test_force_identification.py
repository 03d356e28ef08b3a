"""Identification of milling coefficients from average forces, and the force CSV format.

Synthetic "measurements" come from a numerical integration of the element forces written in
this file (scipy.integrate.quad), not from nlpplan's closed form, so recovering the known
coefficients tests the regression against an independent forward model.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import quad

from nlpplan.errors import ConfigError, ModelError
from nlpplan.process.identification import (
    CSV_COLUMNS,
    ForceRecord,
    IdentificationResult,
    identify_coefficients,
    read_force_csv,
    write_force_csv,
)
from nlpplan.process.milling import SEED001_TABLE2, MillingCoefficients

NAMES = ("Ktc", "Kte", "Krc", "Kre", "Kac", "Kae")
# Seed 001 Table 3, posture 1 / 6333 rpm / ap 2 mm, converted to SI by hand.
TRUE = {"Ktc": 852.65e6, "Kte": 15.30e3, "Krc": -273.55e6, "Kre": -13.65e3,
        "Kac": 196.69e6, "Kae": 3.96e3}
TEETH, D = 3, 0.010


def ref_average(k, rpm, ae, ap, vf, mode="down", teeth=TEETH, diameter=D):
    """Average force on the tool (N), by quad over the engagement window."""
    c = vf / (teeth * rpm / 60.0)
    sweep = math.acos(1.0 - 2.0 * ae / diameter)
    lo, hi = (math.pi - sweep, math.pi) if mode == "down" else (0.0, sweep)

    def element(phi, axis):
        h = c * math.sin(phi)
        ft, fr, fa = (k["Ktc"] * h + k["Kte"], k["Krc"] * h + k["Kre"],
                      k["Kac"] * h + k["Kae"])
        return (-ft * math.cos(phi) - fr * math.sin(phi),
                ft * math.sin(phi) - fr * math.cos(phi), fa)[axis]

    return np.array([teeth * ap / (2 * math.pi)
                     * quad(element, lo, hi, args=(axis,), epsabs=1e-9, epsrel=1e-12)[0]
                     for axis in range(3)])


def records_for(cuts, k=TRUE, mode="down", noise=0.0, rng=None):
    """ForceRecords for (rpm, ae, ap, vf) cuts, optional Gaussian noise (N) on each axis."""
    out = []
    for rpm, ae, ap, vf in cuts:
        force = ref_average(k, rpm, ae, ap, vf, mode)
        if noise:
            force = force + rng.normal(0.0, noise, 3)
        out.append(ForceRecord(rpm, ae, ap, vf, *force))
    return out


def table2_cuts():
    """Seed 001 Table 2 design (half slot; two spindle speed / depth groups, five feeds)."""
    return [(p.spindle_rpm, p.ae, p.ap, p.vf) for p in SEED001_TABLE2]


def mixed_cuts(rng, n=15):
    """Random cuts over seed 001's validation ranges (rpm 3000-8000, ae 0.5-5.5 mm, ...)."""
    return [(rng.uniform(3000, 8000), rng.uniform(0.5e-3, 5.5e-3), rng.uniform(1e-3, 2e-3),
             rng.uniform(4e-3, 12e-3)) for _ in range(n)]


def relative_errors(result):
    return {n: abs(getattr(result.coefficients, n) / TRUE[n] - 1.0) for n in NAMES}


# ----------------------------------------------------------------------------- recovery

@pytest.mark.parametrize("mode", ["down", "up"])
def test_noise_free_table2_design_recovers_coefficients(mode):
    result = identify_coefficients(records_for(table2_cuts(), mode=mode), TEETH, D, mode=mode)
    assert isinstance(result, IdentificationResult)
    assert max(relative_errors(result).values()) < 1e-8
    assert result.n_records == 10
    assert np.all(result.rms < 1e-9)
    np.testing.assert_allclose(result.r_squared, 1.0, atol=1e-12)


def test_single_geometry_several_feeds_is_enough():
    """Paper's method: one (n, ae, ap), five feeds (Table 2 rows 1-5)."""
    result = identify_coefficients(records_for(table2_cuts()[:5]), TEETH, D)
    assert max(relative_errors(result).values()) < 1e-8


# Stated tolerance for noisy data (σ = 0.1 N per axis, 40 records): relative error below 1 %
# for Ktc, Kte, Kre, 3 % for Krc, 5 % for Kac, Kae, and within 4 reported standard errors.
# (Over 60 seeds the worst errors were 0.8 %, 0.9 %, 0.9 %, 2.4 %, 3.8 %, 3.1 %; the largest
# deviation was 3.4 standard errors.)
TOLERANCE = {"Ktc": 0.01, "Kte": 0.01, "Kre": 0.01, "Krc": 0.03, "Kac": 0.05, "Kae": 0.05}


def check_noisy(result):
    errors = relative_errors(result)
    for name in NAMES:
        assert errors[name] < TOLERANCE[name], (name, errors[name])
        deviation = abs(getattr(result.coefficients, name) - TRUE[name])
        assert deviation < 4.0 * getattr(result.standard_errors, name), name


def test_noisy_table2_design_within_stated_tolerance():
    """Table 2 design measured 4 times (40 records), σ = 0.1 N, seeded."""
    rng = np.random.default_rng(20250822)
    records = records_for(table2_cuts() * 4, noise=0.1, rng=rng)
    result = identify_coefficients(records, TEETH, D)
    check_noisy(result)
    np.testing.assert_allclose(result.rms, 0.1, rtol=0.35)
    assert np.all(result.r_squared > 0.99)


def test_noisy_mixed_design_within_stated_tolerance():
    """40 random cuts mixing rpm, ae, ap and vf, σ = 0.1 N, seeded."""
    rng = np.random.default_rng(7)
    records = records_for(mixed_cuts(rng, 40), noise=0.1, rng=rng)
    check_noisy(identify_coefficients(records, TEETH, D))


def test_noise_free_mixed_design_and_other_cutter():
    rng = np.random.default_rng(11)
    cuts = [(rpm, ae * 1.6, ap, vf) for rpm, ae, ap, vf in mixed_cuts(rng, 8)]
    records = []
    for rpm, ae, ap, vf in cuts:
        force = ref_average(TRUE, rpm, ae, ap, vf, "up", teeth=4, diameter=0.016)
        records.append({"spindle_rpm": rpm, "ae": ae, "ap": ap, "vf": vf,
                        "Fx": force[0], "Fy": force[1], "Fz": force[2]})
    result = identify_coefficients(records, 4, 0.016, mode="up")
    assert max(relative_errors(result).values()) < 1e-8
    # the same data as a DataFrame
    frame = pd.DataFrame(records)
    again = identify_coefficients(frame, 4, 0.016, mode="up")
    np.testing.assert_allclose(again.coefficients.as_array(), result.coefficients.as_array(),
                               rtol=1e-12)


def test_residuals_rms_and_report_are_consistent():
    rng = np.random.default_rng(3)
    records = records_for(table2_cuts(), noise=0.5, rng=rng)
    result = identify_coefficients(records, TEETH, D)
    measured = np.array([r.forces() for r in records])
    np.testing.assert_allclose(result.residuals, measured - result.predicted, atol=1e-12)
    np.testing.assert_allclose(result.rms, np.sqrt(np.mean(result.residuals ** 2, axis=0)))
    ss_tot = np.sum((measured - measured.mean(axis=0)) ** 2, axis=0)
    np.testing.assert_allclose(result.r_squared,
                               1 - np.sum(result.residuals ** 2, axis=0) / ss_tot)
    assert result.residuals.shape == (10, 3)
    text = result.report()
    for word in ("Ktc", "Kae", "N/mm", "Fx", "R²", "10 records"):
        assert word in text
    with pytest.raises(ValueError):
        result.residuals[0, 0] = 1.0  # read-only


def test_exactly_determined_design_has_no_standard_errors():
    records = records_for(table2_cuts()[:2])  # 2 records x 3 axes = 6 equations
    result = identify_coefficients(records, TEETH, D)
    assert result.standard_errors is None
    assert max(relative_errors(result).values()) < 1e-8
    assert "Ktc" in result.report()


# ----------------------------------------------------------------------------- bad designs

def test_single_feed_is_underdetermined():
    cut = table2_cuts()[0]
    records = records_for([cut, cut, cut])
    with pytest.raises(ModelError, match="feed") as info:
        identify_coefficients(records, TEETH, D)
    assert "1 distinct feed" in str(info.value)


def test_same_feed_per_tooth_at_different_speeds_is_underdetermined():
    """vf and n scaled together give the same chip thickness: still one feed per tooth."""
    records = records_for([(3000.0, 5e-3, 2e-3, 6e-3), (6000.0, 5e-3, 2e-3, 12e-3)])
    with pytest.raises(ModelError, match="cannot determine"):
        identify_coefficients(records, TEETH, D)


@pytest.mark.parametrize("records, word", [
    ([], "empty"),
    ("forces.csv", "records"),
    ([{"spindle_rpm": 3000.0, "ae": 5e-3}], "missing"),
    ([ForceRecord(3000.0, 5e-3, 2e-3, 10e-3, float("nan"), 1.0, 1.0)] * 2, "Fx"),
    ([ForceRecord(3000.0, 12e-3, 2e-3, 10e-3, 1.0, 1.0, 1.0)] * 2, "records\\[0\\]: ae"),
    ([ForceRecord(3000.0, 5e-3, -2e-3, 10e-3, 1.0, 1.0, 1.0)] * 2, "records\\[0\\]: ap"),
])
def test_bad_records_raise(records, word):
    with pytest.raises(ModelError, match=word):
        identify_coefficients(records, TEETH, D)


def test_bad_cutter_or_mode_raise():
    records = records_for(table2_cuts()[:3])
    with pytest.raises(ModelError, match="teeth"):
        identify_coefficients(records, 0, D)
    with pytest.raises(ModelError, match="diameter"):
        identify_coefficients(records, TEETH, -1.0)
    with pytest.raises(ModelError, match="mode"):
        identify_coefficients(records, TEETH, D, mode="climb")


# ----------------------------------------------------------------------------- CSV

def test_csv_round_trip_and_identification_from_file(tmp_path):
    rng = np.random.default_rng(5)
    records = records_for(table2_cuts(), noise=0.2, rng=rng)
    path = tmp_path / "forces.csv"
    write_force_csv(path, records)
    header = path.read_text().splitlines()[0]
    assert header.split(",") == list(CSV_COLUMNS)
    back = read_force_csv(path)
    assert len(back) == len(records)
    for a, b in zip(records, back):
        np.testing.assert_allclose([a.spindle_rpm, a.ae, a.ap, a.vf, a.Fx, a.Fy, a.Fz],
                                   [b.spindle_rpm, b.ae, b.ap, b.vf, b.Fx, b.Fy, b.Fz],
                                   rtol=1e-14)
    np.testing.assert_allclose(identify_coefficients(back, TEETH, D).coefficients.as_array(),
                               identify_coefficients(records, TEETH, D).coefficients.as_array(),
                               rtol=1e-10)


def test_csv_reads_mm_and_any_column_order(tmp_path):
    path = tmp_path / "forces.csv"
    path.write_text("# Kistler 9257B averages\n"
                    "Fz_N,Fy_N,Fx_N,vf_mm_per_s,ap_mm,ae_mm,spindle_rpm\n"
                    "\n"
                    "8.5, 10.25, 34.0, 8, 1.5, 4.5, 5000\n")
    (record,) = read_force_csv(path)
    np.testing.assert_allclose(
        [record.spindle_rpm, record.ae, record.ap, record.vf, record.Fx, record.Fy, record.Fz],
        [5000.0, 4.5e-3, 1.5e-3, 8e-3, 34.0, 10.25, 8.5], rtol=1e-15)


GOOD_HEADER = ",".join(CSV_COLUMNS)


@pytest.mark.parametrize("lines, words", [
    # bad number on file line 7 (comment, header, blank and data lines before it)
    (["# forces", GOOD_HEADER, "6333,5,2,4,10,5,3", "", "6333,5,2,6,11,5,3",
      "6333,5,2,8,12,5,3", "6333,5,2,abc,13,5,3"],
     ["forces.csv: line 7: column vf_mm_per_s: expected a number, got 'abc'"]),
    ([GOOD_HEADER, "6333,5,2,4,10,5"], ["line 2", "expected 7 fields", "got 6"]),
    ([GOOD_HEADER, "6333,5,0,4,10,5,3"], ["line 2", "ap_mm", "> 0"]),
    ([GOOD_HEADER, "6333,-5,2,4,10,5,3"], ["line 2", "ae_mm"]),
    ([GOOD_HEADER, "0,5,2,4,10,5,3"], ["line 2", "spindle_rpm"]),
    ([GOOD_HEADER, "6333,5,2,-4,10,5,3"], ["line 2", "vf_mm_per_s"]),
    ([GOOD_HEADER, "6333,5,2,4,nan,5,3"], ["line 2", "Fx_N", "finite"]),
    (["6333,5,2,4,10,5,3"], ["line 1", "missing header"]),
    ([GOOD_HEADER + ",temperature_C", "6333,5,2,4,10,5,3,20"],
     ["line 1", "unknown column", "'temperature_C'"]),
    (["spindle_rpm,ae_mm,ap_mm,vf_mm_per_s,Fx_N,Fy_N", "6333,5,2,4,10,5"],
     ["line 1", "missing column", "Fz_N"]),
    ([GOOD_HEADER], ["no data rows"]),
    (["# only a comment"], ["empty file"]),
])
def test_malformed_csv_reports_file_and_line(tmp_path, monkeypatch, lines, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "forces.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as info:
        read_force_csv("forces.csv")
    message = str(info.value)
    assert message.startswith("forces.csv: ")
    for word in words:
        assert word in message, (word, message)


def test_missing_csv_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        read_force_csv(tmp_path / "nope.csv")


def test_table3_row_identification_consistency():
    """Identifying from forces predicted with a Table 3 row returns that row."""
    row = MillingCoefficients.from_mapping(TRUE)
    result = identify_coefficients(records_for(table2_cuts()[:5], k=row.as_dict()), TEETH, D)
    np.testing.assert_allclose(result.coefficients.as_array(), row.as_array(), rtol=1e-8)
