"""format.py's own schema against the tillsim program's (``tillsim schema --json``), so that the
two languages cannot drift: every section in file order with its dtype and rank, and the grain
sections (from the C++ grain-field table, include/tillsim/grain_fields.h) with their shapes and
whether they are required.  format.py keeps working without the program; only this test needs it.
"""
import json
import os
import subprocess

import pytest

import tillsim.format as tf

BIN = os.environ.get("TILLSIM_BIN")
pytestmark = pytest.mark.skipif(not BIN or not os.path.exists(BIN),
                                reason="TILLSIM_BIN (the tillsim program) is not set (ctest sets it)")


@pytest.fixture(scope="module")
def schema():
    out = subprocess.run([BIN, "schema", "--json"], check=True, capture_output=True, text=True, timeout=60)
    return json.loads(out.stdout)


def test_same_format_version(schema):
    assert schema["format_version"] == tf.VERSION


def test_every_section_in_file_order(schema):
    assert [s["name"] for s in schema["sections"]] == list(tf.SCHEMA)


def test_section_dtypes_and_ranks(schema):
    for s in schema["sections"]:
        code, shape, _ = tf.SCHEMA[s["name"]]
        assert tf._DTYPE_NAME[code] == s["dtype"], s["name"]
        assert len(shape) == s["ndim"], s["name"]


def test_grain_sections_match_the_field_table(schema):
    grain = {name: spec for name, spec in tf.SCHEMA.items() if name.startswith("grains/")}
    assert [g["name"] for g in schema["grain_sections"]] == list(grain)
    for g in schema["grain_sections"]:
        code, shape, required = grain[g["name"]]
        assert tf._DTYPE_NAME[code] == g["dtype"], g["name"]
        assert tuple(g["shape"]) == shape, g["name"]
        assert required == g["required"], g["name"]
        assert len(g["components"]) == (shape[1] if len(shape) == 2 else 1), g["name"]


def test_stored_fields_name_their_sections(schema):
    stored = [f for f in schema["grain_fields"] if f["file"] != "not stored"]
    assert {f["section"] for f in stored} == {g["name"] for g in schema["grain_sections"]}
    for f in schema["grain_fields"]:
        assert f["dtype"] in ("f64", "u32") and isinstance(f["unit"], str), f["member"]
