"""Scenario files: parse and check a scenario TOML into frozen dataclasses (steps, checks, world options).

A scenario reads like a flight procedure: a list of ``[[steps]]`` from the closed vocabulary in
:mod:`aerial_tapearm.scenario.steps`, each with a timeout in simulated seconds, and a list of
``[[checks]]`` from :mod:`aerial_tapearm.scenario.checks`, each with its limit. Every mistake is one
:class:`~aerial_tapearm.errors.SpecError` naming the file, the key (``steps[3].altitude_m``) and the
allowed range.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aerial_tapearm.errors import SpecError
from aerial_tapearm.facts import AUTOPILOTS, GPS_RECEIVERS, AutopilotOptions, WorldOptions
from aerial_tapearm.resources import data_path
from aerial_tapearm.specfile import check_document, read_toml

SCHEMA = "tapearm.scenario/1"


@dataclass(frozen=True)
class Param:
    """One parameter of a step or a check.

    Attributes:
        kind: ``float``, ``int``, ``bool``, ``str``, ``vec2`` or ``vec3``.
        lo, hi: Allowed range for numbers (each component of a vector).
        default: Value when absent; ``None`` marks the parameter required... unless ``optional``.
        optional: The parameter may be absent (then it is ``None``).
        choices: Allowed values of a ``str`` parameter.
        doc: One line for the docs, with the unit.
    """

    kind: str
    lo: float | None = None
    hi: float | None = None
    default: Any = None
    optional: bool = False
    choices: tuple[str, ...] = ()
    doc: str = ""


def _check_param(path: object, key: str, value: Any, p: Param) -> Any:
    rng = f"[{'-inf' if p.lo is None else f'{p.lo:g}'}, {'inf' if p.hi is None else f'{p.hi:g}'}]"

    def number(v: Any, k: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SpecError(path, k, f"must be a finite number in {rng}, got {v!r}")
        if (p.lo is not None and v < p.lo) or (p.hi is not None and v > p.hi):
            raise SpecError(path, k, f"= {v!r} is outside the allowed range {rng}")
        return float(v)

    if p.kind == "float":
        return number(value, key)
    if p.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(path, key, f"must be a whole number in {rng}, got {value!r}")
        return int(number(value, key))
    if p.kind == "bool":
        if not isinstance(value, bool):
            raise SpecError(path, key, f"must be true or false, got {value!r}")
        return value
    if p.kind == "str":
        if not isinstance(value, str) or (p.choices and value not in p.choices):
            allowed = f"one of {', '.join(p.choices)}" if p.choices else "a string"
            raise SpecError(path, key, f"must be {allowed}, got {value!r}")
        return value
    if p.kind in ("vec2", "vec3"):
        n = 2 if p.kind == "vec2" else 3
        if not isinstance(value, list) or len(value) != n:
            raise SpecError(path, key, f"must be a list of {n} numbers, got {value!r}")
        return tuple(number(v, f"{key}[{i}]") for i, v in enumerate(value))
    raise ValueError(f"unknown parameter kind {p.kind}")


def parse_params(path: object, prefix: str, table: dict[str, Any], params: dict[str, Param], reserved: tuple[str, ...]) -> dict[str, Any]:
    """Check a table against a parameter schema; returns the values with defaults filled in.

    Args:
        path: The file, for errors.
        prefix: The table's key, for errors (``steps[2]``).
        table: The TOML table.
        params: The schema.
        reserved: Keys handled by the caller (``action``, ``timeout_s``...).
    """
    unknown = sorted(set(table) - set(params) - set(reserved))
    if unknown:
        allowed = sorted(set(params) | set(reserved))
        raise SpecError(path, f"{prefix}.{unknown[0]}", f"unknown key; allowed: {', '.join(allowed)}")
    out: dict[str, Any] = {}
    for name, p in params.items():
        key = f"{prefix}.{name}"
        if name in table:
            out[name] = _check_param(path, key, table[name], p)
        elif p.default is not None:
            out[name] = p.default
        elif p.optional:
            out[name] = None
        else:
            raise SpecError(path, key, f"missing; {p.doc or p.kind}")
    return out


@dataclass(frozen=True)
class StepSpec:
    """One step of a scenario.

    Attributes:
        index: Position in the file (0-based).
        action: The step's name in the vocabulary.
        params: Its checked parameters.
        timeout_s: Simulated seconds after which the step fails.
        label: Optional name used by checks (``during``, ``at_step``); defaults to the action.
    """

    index: int
    action: str
    params: dict[str, Any]
    timeout_s: float
    label: str


@dataclass(frozen=True)
class CheckSpec:
    """One check of a scenario: a kind from the vocabulary, its limit and its parameters."""

    index: int
    kind: str
    limit: float
    params: dict[str, Any]
    name: str


WORLD_PARAMS: dict[str, Param] = {
    "payload_kg": Param("float", 0.0, 2.0, default=0.0, doc="mass of the object to grasp, kg"),
    "payload_position_m": Param("vec2", -50.0, 50.0, default=(0.0, 0.0), doc="object position on the ground (x, y), m"),
    "shelf": Param("bool", default=False, doc="a shelf with a crevice around the object"),
    "shelf_height_m": Param("float", 0.05, 5.0, default=0.5, doc="height of the shelf top, m"),
    "wind_m_s": Param("vec3", -30.0, 30.0, default=(0.0, 0.0, 0.0), doc="constant wind, world frame, m/s"),
    "gust_intensity_m_s": Param("float", 0.0, 10.0, default=0.0, doc="RMS gust speed (Dryden), m/s"),
    "arm_drag": Param("bool", default=True, doc="the air's drag acts on the tape, gripper and payload too (false: the vehicle's body only)"),
    "bar": Param("bool", default=False, doc="a fixed horizontal roller bar (along world y, on two posts) to press the tape against"),
    "bar_position_m": Param("vec3", -50.0, 50.0, default=(1.0, 0.0, 1.0), doc="the bar's centre, world (x, y, z), m"),
    "bar_radius_m": Param("float", 0.002, 0.2, default=0.015, doc="the bar's radius, m"),
}

AUTOPILOT_PARAMS: dict[str, Param] = {
    "kind": Param("str", default="builtin", doc=f"what flies the vehicle: one of {', '.join(AUTOPILOTS)}"),
    "feedforward": Param("bool", default=True, doc="feed the arm's mount wrench to the attitude controller"),
    "gps": Param("str", default="standard", doc="a SITL autopilot's GPS receiver: standard (0.1 m) or rtk (0.01 m)"),
}


@dataclass(frozen=True)
class ScenarioSpec:
    """A checked scenario.

    Attributes:
        name: The scenario's name.
        description: What it shows.
        vehicle: The vehicle (a folder name in vehicles/ or a path).
        seed: Seed of every random process (gusts, noise).
        world: World options.
        autopilot: What flies the vehicle (its options).
        steps: The procedure.
        checks: The verdict.
        path: The file it came from.
    """

    name: str
    description: str
    vehicle: str
    seed: int
    world: WorldOptions
    steps: tuple[StepSpec, ...]
    checks: tuple[CheckSpec, ...]
    path: str = ""
    tags: tuple[str, ...] = field(default_factory=tuple)
    autopilot: AutopilotOptions = field(default_factory=AutopilotOptions)


_KEY_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[[0-9]+\])*)$")


def parse_key(path: object, key: str) -> list[str | int]:
    """Split a dotted scenario key (``world.payload_kg``, ``steps[2].timeout_s``) into table names and array indices.

    Raises:
        SpecError: The key is not of that form.
    """
    parts: list[str | int] = []
    for chunk in key.split("."):
        m = _KEY_PART.match(chunk)
        if m is None:
            raise SpecError(path, key, "is not a dotted key such as world.payload_kg or steps[2].timeout_s")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[([0-9]+)\]", m.group(2)))
    return parts


def apply_overrides(doc: dict[str, Any], overrides: Mapping[str, Any], path: object = "") -> dict[str, Any]:
    """A copy of a parsed scenario document with values set at dotted keys, before it is checked.

    A key names a table entry (``world.gust_intensity_m_s``; a missing table is created) or an entry of an
    array of tables (``steps[2].timeout_s``, ``checks[0].limit``; the entry must exist). The values are
    checked afterwards, with the file's own, by :func:`load_scenario`.

    Args:
        doc: The parsed TOML (left unchanged).
        overrides: Dotted key -> TOML value (number, bool, string, list).
        path: The file, for errors.

    Raises:
        SpecError: A key that is malformed, indexes past an array's end, or goes through a value that is not a table.
    """
    out = copy.deepcopy(doc)
    for key, value in overrides.items():
        node: Any = out
        walked = ""
        parts = parse_key(path, key)
        for i, part in enumerate(parts):
            here = f"{walked}[{part}]" if isinstance(part, int) else (f"{walked}.{part}" if walked else part)
            last = i == len(parts) - 1
            if isinstance(part, int):
                if not isinstance(node, list):
                    raise SpecError(path, walked, f"is not an array of tables, so {key} names nothing")
                if part >= len(node):
                    raise SpecError(path, here, f"no such entry: {walked} has {len(node)} (indices 0 to {len(node) - 1})")
            elif not isinstance(node, dict):
                raise SpecError(path, walked, f"is not a table, so {key} names nothing")
            if last:
                node[part] = copy.deepcopy(value)
            elif isinstance(part, int):
                node = node[part]
            else:
                node = node.setdefault(part, {})
            walked = here
    return out


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> ScenarioSpec:
    """Load and check a scenario file.

    Args:
        path: A path to a scenario TOML, or a name of one in ``scenarios/`` (``deploy`` or ``deploy.toml``).
        overrides: Dotted key -> value set in the file's data before it is checked (see :func:`apply_overrides`),
            so a bad value is reported like one written in the file, with its key and allowed range.

    Raises:
        SpecError: Malformed file, unknown step or check, bad parameter.
    """
    from aerial_tapearm.scenario.checks import CHECKS
    from aerial_tapearm.scenario.steps import STEPS

    p = Path(path)
    if not p.is_file():
        named = data_path("scenarios", p.name if p.suffix == ".toml" else f"{p.name}.toml")
        if named.is_file():
            p = named
        else:
            raise SpecError(path, "", "no such scenario file")
    doc = read_toml(p)
    if overrides:
        doc = apply_overrides(doc, overrides, p)
    name = check_document(doc, p, SCHEMA, {"schema", "name", "description", "vehicle", "seed", "world", "autopilot", "steps", "checks", "tags"})
    vehicle = doc.get("vehicle", "x500_tapearm")
    if not isinstance(vehicle, str):
        raise SpecError(p, "vehicle", "must be a vehicle name or path")
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(p, "seed", f"must be a whole number >= 0, got {seed!r}")
    raw_world = doc.get("world", {})
    if isinstance(raw_world, dict) and "feedforward" in raw_world:
        raise SpecError(p, "world.feedforward", "the feedforward is the autopilot's option now: write it as [autopilot] feedforward = true|false")
    world = WorldOptions(**parse_params(p, "world", raw_world, WORLD_PARAMS, ()))
    autopilot = AutopilotOptions(**parse_params(p, "autopilot", doc.get("autopilot", {}), AUTOPILOT_PARAMS, ()))
    if autopilot.kind not in AUTOPILOTS:
        raise SpecError(p, "autopilot.kind", f"must be one of {', '.join(AUTOPILOTS)}, got {autopilot.kind!r}")
    if autopilot.gps not in GPS_RECEIVERS:
        raise SpecError(p, "autopilot.gps", f"must be one of {', '.join(GPS_RECEIVERS)}, got {autopilot.gps!r}")
    raw_steps = doc.get("steps")
    if not isinstance(raw_steps, list) or not raw_steps:
        raise SpecError(p, "steps", "must be a non-empty array of tables ([[steps]])")
    steps = []
    for i, t in enumerate(raw_steps):
        key = f"steps[{i}]"
        if not isinstance(t, dict):
            raise SpecError(p, key, "must be a table")
        action = t.get("action")
        if action not in STEPS:
            raise SpecError(p, f"{key}.action", f"must be one of {', '.join(sorted(STEPS))}, got {action!r}")
        cls = STEPS[action]
        timeout = t.get("timeout_s", cls.default_timeout_s)
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (0 < timeout <= 3600):
            raise SpecError(p, f"{key}.timeout_s", f"must be a number of simulated seconds in (0, 3600], got {timeout!r}")
        label = t.get("label", action)
        if not isinstance(label, str) or not label:
            raise SpecError(p, f"{key}.label", "must be a non-empty string")
        params = parse_params(p, key, t, cls.params, ("action", "timeout_s", "label"))
        cls.validate(p, key, params)
        steps.append(StepSpec(i, action, params, float(timeout), label))
    labels = [s.label for s in steps]
    raw_checks = doc.get("checks", [])
    if not isinstance(raw_checks, list):
        raise SpecError(p, "checks", "must be an array of tables ([[checks]])")
    checks = []
    for i, t in enumerate(raw_checks):
        key = f"checks[{i}]"
        if not isinstance(t, dict):
            raise SpecError(p, key, "must be a table")
        kind = t.get("kind")
        if kind not in CHECKS:
            raise SpecError(p, f"{key}.kind", f"must be one of {', '.join(sorted(CHECKS))}, got {kind!r}")
        cls = CHECKS[kind]
        limit = t.get("limit")
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not math.isfinite(limit):
            raise SpecError(p, f"{key}.limit", f"must be a finite number ({cls.unit}), got {limit!r}")
        params = parse_params(p, key, t, cls.params, ("kind", "limit", "name"))
        for ref_key in ("during", "at_step", "from_step"):
            ref = params.get(ref_key)
            if ref is not None and ref not in labels:
                raise SpecError(p, f"{key}.{ref_key}", f"names no step; step labels: {', '.join(labels)}")
        cname = t.get("name", kind if kind not in [c.kind for c in checks] else f"{kind}_{i}")
        checks.append(CheckSpec(i, kind, float(limit), params, str(cname)))
    tags = doc.get("tags", [])
    if not isinstance(tags, list) or not all(isinstance(x, str) for x in tags):
        raise SpecError(p, "tags", "must be a list of strings")
    return ScenarioSpec(name, str(doc.get("description", "")), vehicle, seed, world, tuple(steps), tuple(checks), str(p), tuple(tags), autopilot)


def scenario_files() -> list[Path]:
    """Every scenario file shipped in ``scenarios/``, sorted."""
    return sorted(data_path("scenarios").glob("*.toml"))
