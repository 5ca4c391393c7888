"""The ctypes mirrors agree with the Rust types, field by field."""

import ctypes
import json
import subprocess
from pathlib import Path

import pytest
from conftest import pliant_bin

from pliant import _layout, wire


def rust_layout() -> dict:
    out = subprocess.run([str(pliant_bin()), "wire", "layout", "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def test_every_mirror_matches_pliant_wire_layout():
    rust = rust_layout()
    assert rust["schema"] == "pliant-wire-layout/v1"
    assert len(rust["types"]) == len(wire.ALL_TYPES) == 16
    assert wire.check_layout(rust) == []


def test_the_check_finds_a_drifted_mirror():
    rust = rust_layout()
    status = next(t for t in rust["types"] if t["rust_name"] == "Status")
    status["fields"][1]["offset"] += 8
    status["type_name"] = "pliant/Status/v2"
    problems = wire.check_layout(rust)
    assert any("Status.type_name" in p for p in problems), problems
    assert any("Status.fields" in p for p in problems), problems


def test_type_names_sizes_and_alignment_are_what_iceoryx2_compares():
    assert wire.Status.type_name() == "pliant/Status/v1"
    assert ctypes.sizeof(wire.Status) == 10 * 8 + 4 * 4 + 5 * 16 * 8 + 3 * 8 + 4 * 8
    assert all(ctypes.alignment(t) == 8 for t in wire.ALL_TYPES)


def test_the_layout_table_is_what_pliant_wire_python_prints():
    out = subprocess.run([str(pliant_bin()), "wire", "python"], check=True, capture_output=True, text=True)
    installed = Path(_layout.__file__).read_text(encoding="utf-8")
    assert installed == out.stdout, (
        f"{_layout.__file__} differs from `pliant wire python`: regenerate python/pliant/_layout.py with it"
    )


def test_every_field_has_its_unit_and_doc_from_the_table():
    assert wire.Sensors.unit("q_s") == "rad"
    assert wire.Sensors.unit("qd_s") == "rad/s"
    assert wire.Sensors.unit("stamp_ns") == "ns"
    assert wire.Status.unit("x_n_orientation") == "1"
    assert wire.Status.unit("seq") == ""
    assert wire.Wrench.unit("force") == "N"
    assert "motor side of the spring" in wire.Sensors.doc("q_s")
    assert "- ``q_s`` [rad]: q_s: joint position" in (wire.Sensors.__doc__ or "")
    for t in wire.ALL_TYPES:
        names = [name for name, _ in t._fields_]
        assert [f.name for f in t.fields()] == names, t.__name__
        for f in t.fields():
            assert f.doc, f"{t.__name__}.{f.name}"
            assert (f.unit == "ns") == f.name.endswith("_ns"), f"{t.__name__}.{f.name}"
            assert getattr(t, f.name).offset == f.offset, f"{t.__name__}.{f.name}"


def test_a_class_the_table_does_not_describe_is_refused(monkeypatch):
    with pytest.raises(TypeError, match="no sample of this name"):

        class Nonsense(wire._Sample):
            pass

    type_name, doc, fields = wire._TABLE["HalOwner"]
    moved = [f._replace(offset=f.offset + 8) if f.name == "pid" else f for f in fields]
    monkeypatch.setitem(wire._TABLE, "HalOwner", (type_name, doc, moved))
    with pytest.raises(TypeError, match="HalOwner.pid: ctypes puts it at 24, wire at 32"):

        class HalOwner(wire._Sample):
            pass
