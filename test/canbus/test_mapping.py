"""The mapping file against the DBC: accepted when consistent, refused at load naming the problem."""

import math

import pytest
from hypothesis import given, strategies as st

from can_support import DBC, MAPPING, dbc_variant, mapping_variant
from crawler_sm_adrc.canbus import mapping
from crawler_sm_adrc.canbus.mapping import TrackUnits
from crawler_sm_adrc.core.params import ParameterError


def test_default_mapping_loads_every_section():
    m = mapping.load(DBC, MAPPING)
    assert set(m.frames) == {"command", "feedback_left", "feedback_right", "status"}
    cmd = m.frames["command"]
    assert set(cmd.signals) == {"left", "right", "mode", "enable", "counter", "checksum"}
    assert cmd.counter_modulo == 16 and m.frames["status"].counter_modulo == 256
    assert cmd.checksum_byte == 7 and m.frames["status"].checksum_byte is None
    # ids are unique, all 11-bit
    ids = [f.frame_id for f in m.frames.values()]
    assert len(set(ids)) == 4 and all(i < 0x800 and not f.is_extended for i, f in zip(ids, m.frames.values()))


def test_relative_paths_resolve_against_the_package_not_the_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    m = mapping.load("config/m8.dbc", "config/m8_mapping.yaml")
    assert m.dbc_path == DBC and m.mapping_path == MAPPING


@pytest.mark.parametrize("section,key,bad", [
    ("command", "message", "M8_Cmd"),
    ("feedback_left", "message", "M8_FeedbackLeftt"),
    ("command", "left", "CMD_Lft"),
    ("command", "checksum", "CMD_Crc"),
    ("feedback_right", "current", "FBR_Amps"),
    ("status", "battery", "ST_Vbat"),
])
def test_a_name_missing_from_the_dbc_is_refused_by_name(tmp_path, section, key, bad):
    path = mapping_variant(tmp_path, lambda d: d[section].__setitem__(key, bad))
    with pytest.raises(ParameterError) as err:
        mapping.load(DBC, path)
    assert f"'{bad}'" in str(err.value) and section in str(err.value)


def test_every_problem_is_named_at_once(tmp_path):
    def edit(d):
        d["command"]["right"] = "NOPE_1"
        d["feedback_left"]["faults"] = "NOPE_2"
        d["integrity"]["checksum"] = "md5"
        d["command"]["colour"] = "red"
    with pytest.raises(ParameterError) as err:
        mapping.load(DBC, mapping_variant(tmp_path, edit))
    text = str(err.value)
    for name in ("NOPE_1", "NOPE_2", "md5", "colour"):
        assert name in text


@pytest.mark.parametrize("edit,needle", [
    (lambda d: d.pop("status"), "missing section 'status'"),
    (lambda d: d["command"].pop("left"), "command.left: required"),
    (lambda d: d["command"].__setitem__("right", "CMD_Left"), "already mapped"),
    (lambda d: d["feedback_right"].__setitem__("message", "M8_FeedbackLeft"), "both name message"),
    (lambda d: d["command"].__setitem__("counter_width", 5), "at least counter_width=5"),
    (lambda d: d["command"].__setitem__("mode_values", {"voltage": 0, "speed": 4}), "mode_values.speed"),
    (lambda d: d["command"].__setitem__("mode_values", {"voltage": 0}), "command.mode_values"),
    (lambda d: d["feedback_left"].__setitem__("speed_unit", "rad/s"), "speed_unit"),
    (lambda d: d["track"].__setitem__("gear_ratio", -30), "gear_ratio"),
    (lambda d: d["track"].__setitem__("left_sign", 2), "left_sign"),
    (lambda d: d.__setitem__("extra", {}), "unknown section 'extra'"),
    (lambda d: d["status"].__setitem__("fault_bits", {"zero": "x"}), "fault_bits"),
    (lambda d: d["command"].__setitem__("checksum", "CMD_AliveCounter"), "already mapped"),
])
def test_inconsistent_mappings_are_refused(tmp_path, edit, needle):
    with pytest.raises(ParameterError) as err:
        mapping.load(DBC, mapping_variant(tmp_path, edit))
    assert needle in str(err.value)


def test_a_checksum_signal_must_fill_one_byte(tmp_path):
    dbc = dbc_variant(tmp_path, "SG_ CMD_Checksum : 56|8@1+", "SG_ CMD_Checksum : 56|6@1+")
    with pytest.raises(ParameterError, match="CMD_Checksum.*8-bit"):
        mapping.load(dbc, MAPPING)


def test_a_big_endian_checksum_byte_is_found(tmp_path):
    # Motorola numbering: an 8-bit signal starting (MSB) at bit 63 fills byte 7.
    dbc = dbc_variant(tmp_path, "SG_ CMD_Checksum : 56|8@1+", "SG_ CMD_Checksum : 63|8@0+")
    assert mapping.load(dbc, MAPPING).frames["command"].checksum_byte == 7


def test_optional_quantities_may_be_absent(tmp_path):
    def edit(d):
        for key in ("mode", "enable", "counter", "checksum", "mode_values"):
            d["command"].pop(key)
        d["feedback_left"]["current"] = None
    m = mapping.load(DBC, mapping_variant(tmp_path, edit))
    assert set(m.frames["command"].signals) == {"left", "right"}
    assert m.frames["command"].counter is None and m.frames["command"].checksum_byte is None
    assert "current" not in m.frames["feedback_left"].signals


def test_missing_or_broken_files_are_parameter_errors(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        mapping.load(tmp_path / "none.dbc", MAPPING)
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ this is not a dbc")
    with pytest.raises(ParameterError, match="bad.dbc"):
        mapping.load(bad, MAPPING)
    with pytest.raises(ParameterError, match="cannot read"):
        mapping.load(DBC, tmp_path / "none.yaml")


def test_dbc_range_is_snapped_inward_to_the_raw_grid(tmp_path):
    dbc = dbc_variant(tmp_path, "(0.002,0) [-60|60]", "(0.002,0) [-59.9993|59.9993]")
    lo, hi = mapping.load(dbc, MAPPING).frames["command"].ranges["CMD_Left"]
    assert hi == pytest.approx(59.998) and lo == pytest.approx(-59.998)


def test_fault_names():
    m = mapping.load(DBC, MAPPING)
    assert m.fault_names("feedback_left", 0b101) == ["overcurrent", "hall_sensor"]
    assert m.fault_names("status", 0x80) == ["bit7"]
    assert m.fault_names("status", 0) == []


def test_rpm_conversion_through_gear_and_wheel():
    t = TrackUnits(gear_ratio=30.0, wheel_radius=0.09)
    # 3000 rpm = 314.16 rad/s at the motor, /30 at the sprocket, times 0.09 m
    assert t.rpm_to_mps(3000.0) == pytest.approx(3000 * 2 * math.pi / 60 / 30 * 0.09)
    assert t.rpm_to_mps(3000.0) == pytest.approx(0.9425, abs=1e-4)


@given(st.floats(-5.0, 5.0), st.floats(1.0, 100.0), st.floats(0.01, 1.0))
def test_rpm_conversion_inverts(v, n, r):
    t = TrackUnits(gear_ratio=n, wheel_radius=r)
    assert t.rpm_to_mps(t.mps_to_rpm(v)) == pytest.approx(v, abs=1e-12)
