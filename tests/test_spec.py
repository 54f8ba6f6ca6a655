"""Arm spec files: the shipped spec loads with full provenance; every kind of mistake gets one clear error."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from aerial_tapearm.arm.spec import load_arm_spec
from aerial_tapearm.errors import SpecError
from aerial_tapearm.resources import data_path

ARM_TOML = data_path("vehicles", "pinched_tape_arm", "arm.toml")


def test_shipped_spec_has_provenance_for_every_value() -> None:
    spec = load_arm_spec()
    assert spec.name == "pinched_tape_arm"
    assert len(spec.provenance) >= 30
    assert {p.source for p in spec.provenance.values()} <= {"paper", "derived", "assumed"}
    assert all(p.note for p in spec.provenance.values())
    # the paper's stated numbers are marked as such
    for key in ("geometry.l1_min_m", "geometry.hinge_limit_deg", "mass.node_kg", "mass.base_kg", "geometry.tape_length_m"):
        assert spec.provenance[key].source == "paper", key
    assert spec.mass.node_kg + spec.mass.base_kg == pytest.approx(0.535)


def test_load_by_name_path_and_folder() -> None:
    a = load_arm_spec("pinched_tape_arm")
    b = load_arm_spec(ARM_TOML)
    c = load_arm_spec(ARM_TOML.parent)
    assert a == b == c


def _write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = ARM_TOML.read_text(encoding="utf-8")
    assert old in text, old
    p = tmp_path / "arm.toml"
    p.write_text(text.replace(old, new, 1), encoding="utf-8")
    return p


@pytest.mark.parametrize(
    "old,new,key,fragment",
    [
        ("hinge_limit_deg = { value = 55.0,", "hinge_limit_deg = { value = 95.0,", "geometry.hinge_limit_deg", "[1, 89]"),
        ("thickness_m = { value = 1.27e-4,", 'thickness_m = { value = "thin",', "tape.thickness_m", "must be a number"),
        ("node_kg = { value = 0.163, source = \"paper\"", "node_kg = { value = 0.163, source = \"guess\"", "mass.node_kg.source", "paper, derived, assumed"),
        ("segments_per_section = { value = 4,", "segments_per_section = { value = 4.5,", "model.segments_per_section", "whole number"),
        ("poisson_ratio = { value = 0.3,", "poisson_ratio = { value = nan,", "tape.poisson_ratio", "finite"),
        ("[mass]\n", "[mass]\nwheels = { value = 4, source = \"assumed\" }\n", "mass.wheels", "unknown key"),
        ("l1_initial_m = { value = 0.076,", "l1_initial_m = { value = 0.05,", "geometry.l1_initial_m", "l1_min_m"),
    ],
)
def test_bad_values_name_file_key_and_range(tmp_path: Path, old: str, new: str, key: str, fragment: str) -> None:
    path = _write_variant(tmp_path, old, new)
    with pytest.raises(SpecError) as info:
        load_arm_spec(path)
    msg = str(info.value)
    assert str(path) in msg
    assert key in msg
    assert fragment in msg
    assert "\n" not in msg


def test_missing_key_and_syntax_error(tmp_path: Path) -> None:
    p = _write_variant(tmp_path, 'width_m = { value = 0.0254, source = "derived", note = "1 in tape, w = R0 * alpha" }\n', "")
    with pytest.raises(SpecError, match=re.escape("tape.width_m: missing")):
        load_arm_spec(p)
    p.write_text("schema = 'tapearm.arm/1'\n[geometry\n", encoding="utf-8")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_arm_spec(p)


def test_unknown_name_lists_known_models() -> None:
    with pytest.raises(SpecError, match="pinched_tape_arm"):
        load_arm_spec("no_such_arm")


def test_replace_checks_ranges() -> None:
    spec = load_arm_spec()
    assert spec.replace("model", segments_per_section=8).model.segments_per_section == 8
    with pytest.raises(SpecError, match="model.segments_per_section"):
        spec.replace("model", segments_per_section=0)
