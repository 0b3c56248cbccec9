"""The formation laws gcf-mesh runs, and the one way from a scenario file to its law.

:data:`LAWS` maps a law's name to its :class:`~gcf_mesh.laws.base.Law`. ``sim``, ``up``
(robot, plant, supervisor), ``analyze``, ``sweep`` and the paper's reproduction all go
through :func:`parse_scenario` / :func:`load_scenario` and :func:`law_of`; nothing outside
this package asks what type a scenario is.

A file says its law in ``controller.law`` (a law of the leader-follower formation task:
groups, a path leader, slots), or by a top-level section only that law's files have (PFC:
``pfc``). Adding a law is one folder under ``gcf_mesh/laws/`` (its pure mathematics in
:mod:`gcf_mesh.core`) and one entry below.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import bounds_as_warnings, parse_yaml, printable, read_scenario_text
from gcf_mesh.laws.base import Law
from gcf_mesh.laws.gcf import GCF, KANAYAMA
from gcf_mesh.laws.lpsi import LPSI
from gcf_mesh.laws.pfc import PFC
from gcf_mesh.scenario import RunSpec, Scenario, formation_from_data

__all__ = [
    "LAWS",
    "Law",
    "formation",
    "formation_laws",
    "law_of",
    "load_scenario",
    "parse_formation",
    "parse_recorded",
    "parse_scenario",
    "set_law",
    "with_options",
    "with_topology",
]

LAWS: dict[str, Law] = {law.name: law for law in (GCF, KANAYAMA, LPSI, PFC)}
"""Every registered law by name, in the order ``validate`` and the README list them."""


def formation_laws() -> tuple[str, ...]:
    """Names of the laws of the leader-follower formation task (``controller.law``)."""
    return tuple(n for n, law in LAWS.items() if law.read_controller is not None)


def law_of(spec: RunSpec) -> Law:
    """The law that runs ``spec``."""
    return LAWS[spec.law]


def formation(spec: RunSpec) -> Scenario | None:
    """``spec`` if its law's formation can be re-planned (robots join and leave, the
    supervisor publishes a roster), else None."""
    return spec if law_of(spec).replans and isinstance(spec, Scenario) else None


def parse_scenario(text: str, source: str = "<scenario>") -> RunSpec:
    """Parse and validate scenario YAML ``text`` (any law); ``source`` names it in errors."""
    return _from_data(parse_yaml(text, source), text, source)


def parse_recorded(text: str, source: str = "<recording>") -> RunSpec:
    """:func:`parse_scenario` of a finished run's scenario (a recording's attachment), where
    a slot beyond its robot's limits, and a value beyond any bound of this version
    (:func:`~gcf_mesh.fields.bounds_as_warnings`: a bound added or tightened since the run),
    are warnings (:attr:`~gcf_mesh.scenario.RunSpec.warnings`), not errors: the run
    happened (recorded before validation checked it, or under ``feasibility: warn``) and is
    measured as it was. ``text`` is kept as it is."""
    data = parse_yaml(text, source)
    if isinstance(data, dict) and "feasibility" not in data:
        data = {**data, "feasibility": "warn"}
    with bounds_as_warnings() as broken:
        spec = _from_data(data, text, source)
    if not broken:
        return spec
    noted = tuple(
        f"{err.field}: {err.message}: a bound of this version, which the recorded run "
        "predates; analysed as recorded"
        for err in broken
    )
    return replace(spec, warnings=(*noted, *spec.warnings))


def parse_formation(text: str, source: str = "<scenario>") -> Scenario:
    """:func:`parse_scenario` of a scenario whose formation can be re-planned (any law of
    the formation task); another law's is a :class:`ScenarioError`."""
    spec = parse_scenario(text, source)
    planned = formation(spec)
    if planned is None:
        raise ScenarioError(source, "", f"expected a formation scenario, got law {spec.law}")
    return planned


def load_scenario(path: str | Path) -> RunSpec:
    """Load and validate the scenario file at ``path`` (read once, see
    :func:`~gcf_mesh.fields.read_scenario_text`)."""
    return parse_scenario(read_scenario_text(path), printable(os.fspath(path)))


def _from_data(data: Any, text: str, source: str) -> RunSpec:
    if isinstance(data, dict):
        for law in LAWS.values():
            if law.parse is not None and law.section in data:
                try:
                    return law.parse(data, text, source)
                except ValueError as exc:
                    if isinstance(exc, ScenarioError):
                        raise
                    raise ScenarioError(source, "", printable(str(exc))) from None
    readers = {
        name: law.read_controller for name, law in LAWS.items() if law.read_controller is not None
    }
    return formation_from_data(data, text, source, readers)


def set_law(data: dict[str, Any], name: str) -> None:
    """Rewrite parsed scenario ``data`` in place to run under law ``name`` (``--law``).

    A formation law's file keeps its ``controller`` section where the new law reads the same
    section (GCF and Kanayama share their gains); otherwise the section becomes
    ``{law: NAME}`` plus the file's ``max_age``, so the new law runs with its own default
    gains (each law's gains are its own; the defaults are the README's gains policy).
    Raises :class:`ValueError` naming what is possible."""
    names = formation_laws()
    if name not in names:
        raise ValueError(f"expected one of {', '.join(names)}, got {name!r}")
    own = next((law for law in LAWS.values() if law.parse is not None and law.section in data),
               None)  # fmt: skip
    if own is not None:
        raise ValueError(f"{own.name} scenarios run only under {own.name}, not {name}")
    section = data.get("controller")
    section = dict(section) if isinstance(section, dict) else {}
    before = LAWS.get(str(section.get("law")))
    if before is None or before.read_controller is not LAWS[name].read_controller:
        section = {k: v for k, v in section.items() if k == "max_age"}
    section["law"] = name
    data["controller"] = section


def with_options(
    spec: RunSpec,
    *,
    law: str | None = None,
    consensus: str | None = None,
    clock: str | None = None,
    time_scale: float | None = None,
    seed: int | None = None,
) -> RunSpec:
    """``spec`` with command-line options applied to its text and validated again as a
    whole (``sim``, ``up`` and ``sweep`` all apply their options here, so what robot
    processes and recordings read is what runs). A bad option value is a
    :class:`ScenarioError` naming the field it set; None leaves a field as it is."""
    if all(v is None for v in (law, consensus, clock, time_scale, seed)):
        return spec
    import yaml

    data = parse_yaml(spec.text, spec.source)
    if law is not None:
        try:
            set_law(data, law)
        except ValueError as exc:
            raise ScenarioError(spec.source, "controller.law", str(exc)) from None
    if consensus is not None:
        if not isinstance(data.get("controller"), dict):
            raise ScenarioError(spec.source, "controller.consensus", "needs a formation law")
        data["controller"]["consensus"] = consensus
    if clock is not None or time_scale is not None:
        section = data.get("clock")
        section = dict(section) if isinstance(section, dict) else {}
        if clock is not None:
            section["mode"] = clock
        if time_scale is not None:
            section["time_scale"] = time_scale
        data["clock"] = section
    if seed is not None:
        data["seed"] = seed
    text = yaml.safe_dump(data, sort_keys=False)
    return parse_scenario(text, f"{spec.source} (with the command line's options)")


def with_topology(
    spec: RunSpec, mode: str, *, k: int | None = None, radius: float | None = None
) -> Scenario:
    """``spec`` (a formation scenario) with its ``topology`` section replaced by
    ``{mode, k, radius}`` (the ones given) and validated again as a whole, as
    :func:`with_options` does: the variants "without grouping" a study compares
    (``grouped``, ``flat``, ``star``, ``nearest`` with ``k``, ``range`` with ``radius``
    [m]; ``gcf-mesh sweep --topology`` reads them from words such as ``nearest:3``,
    :func:`gcf_mesh.sweep.parse_topologies`). A bad value, a missing parameter, a law that
    cannot run the mode or a range start without a spanning tree is a
    :class:`ScenarioError` naming the field
    (``topology.k``, ``topology.radius``, ``topology.mode``)."""
    import yaml

    data = parse_yaml(spec.text, spec.source)
    if not isinstance(data, dict) or formation(spec) is None:
        raise ScenarioError(spec.source, "topology", f"needs a formation law, not {spec.law}")
    section: dict[str, Any] = {"mode": mode}
    if k is not None:
        section["k"] = k
    if radius is not None:
        section["radius"] = radius
    data["topology"] = section
    text = yaml.safe_dump(data, sort_keys=False)
    return parse_formation(text, f"{spec.source} (with topology {mode})")
