"""The vehicle parameter dataclasses: one source for Table 5.1, and validation at construction that
names the field, the value and the source (never a bare TypeError/ValueError)."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from bayesval.errors import ParameterError
from bayesval.vehicles.params import LOAD_SENSITIVITY, TABLE_5_1, UNITS, AbstractParams
from bayesval.vehicles.reference_params import FIELD_DOCS, ReferenceParams
from bayesval.vehicles.tyres import MagicFormulaLateral

#: Table 5.1 of the thesis as printed ("Vehicle parameters values after calibration")
PRINTED_TABLE_5_1 = {
    "m1": 7318.2, "m2": 7030.0, "Izz1": 26264, "Izz2": 82661, "l11": 1.00, "l12": 2.70, "l21": 1.36,
    "l22": 2.66, "l23": 3.96, "lc12": 2.12, "lc21": 5.44, "Ccy11": 5.32, "Ccy12": 6.13, "Ccy21": 6.15,
    "Ccy22": 6.15, "Ccy23": 6.15,
}
#: the reference model's name of each Table 5.1 value it takes (its tridem axles share one Ccy2)
REFERENCE_NAMES = {**{k: k for k in PRINTED_TABLE_5_1 if not k.startswith("Ccy2")},
                   "Ccy21": "Ccy2", "Ccy22": "Ccy2", "Ccy23": "Ccy2"}

BAD_VALUES = [
    ("abc", "must be a number"),
    (None, "must be a number"),
    (True, "must be a number"),
    ([1.0], "must be a number"),
    (float("nan"), "must be finite"),
    (float("inf"), "must be finite"),
    (-float("inf"), "must be finite"),
    (-1.0, "must be > 0"),
    (0.0, "must be > 0"),
]


# --------------------------------------------------------------------------------- Table 5.1
def test_table_5_1_is_the_printed_table_and_the_abstract_defaults():
    assert TABLE_5_1 == PRINTED_TABLE_5_1
    assert set(UNITS) == set(TABLE_5_1) | set(LOAD_SENSITIVITY)
    # the load sensitivities of the cornering coefficients default to 0: the thesis's model
    assert AbstractParams().as_dict() == {**PRINTED_TABLE_5_1, **dict.fromkeys(LOAD_SENSITIVITY, 0.0)}


def test_the_reference_takes_table_5_1_and_documents_it_as_the_thesis():
    ref = ReferenceParams()
    for name, ref_name in REFERENCE_NAMES.items():
        assert getattr(ref, ref_name) == PRINTED_TABLE_5_1[name], name
        units, source, _ = FIELD_DOCS[ref_name]
        assert source == "T" and units == UNITS[name], ref_name
    # every value FIELD_DOCS attributes to the thesis's Table 5.1 is one of them
    table_fields = {n for n, (_, src, desc) in FIELD_DOCS.items() if src == "T"}
    assert set(REFERENCE_NAMES.values()) <= table_fields


# --------------------------------------------------------------------------------- AbstractParams
@pytest.mark.parametrize("value, reason", BAD_VALUES)
def test_abstract_params_reject_bad_values_at_construction(value, reason):
    with pytest.raises(ParameterError) as err:
        AbstractParams(m1=value)
    assert err.value.field == "m1" and err.value.value is value and reason in err.value.reason
    assert "[kg]" in err.value.reason


@pytest.mark.parametrize("value, reason", BAD_VALUES)
def test_abstract_with_overrides_keeps_the_source(value, reason):
    with pytest.raises(ParameterError) as err:
        AbstractParams().with_overrides(source="study.toml", Ccy11=value)
    assert (err.value.field, err.value.source) == ("Ccy11", "study.toml")
    assert reason in err.value.reason and "(in study.toml)" in str(err.value)


def test_abstract_with_overrides_names_an_unknown_parameter_and_its_source():
    with pytest.raises(ParameterError) as err:
        AbstractParams().with_overrides(source="--set", Cyy11=5.0)
    assert (err.value.field, err.value.source) == ("Cyy11", "--set") and "unknown" in err.value.reason


def test_abstract_params_store_any_real_number_as_a_float():
    p = AbstractParams(m1=np.int64(7000), m2=np.float32(7030.0), Izz1=26264)
    assert all(type(v) is float for v in p.as_dict().values())
    assert (p.m1, p.m2, p.Izz1) == (7000.0, 7030.0, 26264.0)
    q = AbstractParams().with_overrides(source="x", l11=1)
    assert type(q.l11) is float and q.l11 == 1.0 and q == AbstractParams(l11=1.0)


# --------------------------------------------------------------------------------- ReferenceParams
@pytest.mark.parametrize("value, reason", BAD_VALUES)
def test_reference_params_reject_bad_values_with_the_source(value, reason):
    with pytest.raises(ParameterError) as err:
        ReferenceParams(Izz2=value)
    assert err.value.field == "Izz2" and reason in err.value.reason and err.value.source is None
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="study.toml", Izz2=value)
    assert (err.value.field, err.value.source) == ("Izz2", "study.toml") and reason in err.value.reason


@pytest.mark.parametrize("value", [-0.1, float("nan"), "0.6", True])
def test_fields_that_may_be_zero_reject_negative_and_non_numbers(value):
    assert ReferenceParams(relaxation_length=0).relaxation_length == 0.0
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="s", relaxation_length=value)
    assert (err.value.field, err.value.source) == ("relaxation_length", "s")


@pytest.mark.parametrize("value, expected", [(True, True), (False, False), (np.bool_(True), True), (1, True),
                                             (0.0, False)])
def test_reduction_switches_take_booleans_or_one_and_zero(value, expected):
    p = ReferenceParams().with_overrides(source="--set", rigid_roll=value)
    assert p.rigid_roll is expected


@pytest.mark.parametrize("value", ["yes", 2, 0.5, float("nan"), None])
def test_reduction_switches_reject_anything_else(value):
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="study.toml", linear_tyres=value)
    assert (err.value.field, err.value.source) == ("linear_tyres", "study.toml")
    assert "true or false" in err.value.reason


def test_reference_relations_name_the_field_and_the_source():
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="study.toml", l22=5.0)
    assert err.value.field == "l21/l22/l23" and err.value.source == "study.toml"
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="study.toml", m_unsprung2=3000.0)
    assert err.value.field == "m_unsprung2" and err.value.source == "study.toml"


def test_reference_params_store_floats_and_bools():
    p = ReferenceParams(track2=2, rigid_roll=np.bool_(True))
    d = p.as_dict()
    assert type(d["track2"]) is float and d["rigid_roll"] is True
    assert all(type(v) is (bool if FIELD_DOCS[k][0] == "bool" else float) for k, v in d.items())


def test_the_tyre_must_be_magic_formula_coefficients():
    with pytest.raises(ParameterError) as err:
        ReferenceParams(tyre={"PKY1": 9.5})
    assert err.value.field == "tyre"
    with pytest.raises(ParameterError) as err:
        ReferenceParams().with_overrides(source="study.toml", tyre=MagicFormulaLateral())
    assert err.value.field == "tyre" and "unknown" in err.value.reason


# --------------------------------------------------------------------------------- MagicFormulaLateral
@pytest.mark.parametrize("name, value, reason", [
    ("FNOMIN", 0.0, "must be > 0"), ("PKY2", -2.0, "must be > 0"), ("PCY1", "1.3", "must be a number"),
    ("PDY2", float("nan"), "must be finite"), ("PEY1", math.inf, "must be finite"),
])
def test_tyre_coefficients_are_checked(name, value, reason):
    with pytest.raises(ParameterError) as err:
        MagicFormulaLateral(**{name: value})
    assert err.value.field == f"tyre.{name}" and reason in err.value.reason


def test_tyre_coefficients_that_may_be_negative_are_accepted():
    tyre = MagicFormulaLateral(PDY2=-0.1, PEY1=-0.5, PEY2=0.0)
    assert (tyre.PDY2, tyre.PEY1, tyre.PEY2) == (-0.1, -0.5, 0.0)
    assert all(type(getattr(tyre, f.name)) is float for f in fields(tyre))
