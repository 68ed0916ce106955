"""Preparation (driver side): trims, designs and references, made once per output folder.

Everything a run needs that does not depend on its draw is made here, once, before any run:
the trim of every flight point, every controller's design at every point, and the reference
every controller follows at a point; they are written into the output folder and reused on resume.

Reference (the ideal model, hence y_m, the feedforward and the tracking error). With
``reference = "flight_point"`` (the default) every controller flown at a point follows the *same*
ideal model: :func:`~flightsmc.flight.closed_loop.default_ideal_model` of the channel linearised at
that point's own trim (an LQR ideal model with a quarter of each input's range as its input scaling,
what :func:`~flightsmc.flight.closed_loop.fly` builds by default). It is what the pilot should get
there and its feedforward u_ff = L_x x_m + L_r r is the best linear one for that plant, so it depends
on the flight point only, never on the controller: tracking errors of different controllers at a
point are measured against one reference, and a comparison (scheduled against single-point, a
sliding-mode design against the LQG baseline) compares feedback laws only. It is made once per
output directory in the driver (``references.json``, reused on resume, the same for any number of
workers) and shipped to the workers with each run. ``reference = "design"`` is the former
behaviour, kept for comparison: :func:`~flightsmc.flight.closed_loop.fly`'s default, the ideal model
of the *flown design's* triple, so that each controller is scored against a reference of its own (a
scheduled design's interpolated triple moves its reference and its feedforward with it). At the
point a design was made at, both references are the same model.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CampaignError, FlightSmcError, SimulationError
from ..safe_io import check_output_dir, confined, controller_frames, plain_name, read_json, write_json
from .definition import Campaign, ControllerSpec

__all__ = ["prepare_campaign", "reference_model", "load_reference"]


def _cached(path: Path, what: str) -> Any:
    """A file the preparation made (trims, designs, references), read back with bounds; a corrupted
    one is an error that says how to have it remade."""
    try:
        return read_json(path, what, CampaignError)
    except CampaignError as exc:
        raise CampaignError(f"{exc}; delete that file to have it remade") from None


def prepare_campaign(campaign: Campaign, out: Path, *, say: Any = None) -> dict[str, Any]:
    """Trim every point, make every controller's design at every flight point, check the file.

    Done once per output directory: ``campaign.json``, ``trims.json``, ``references.json`` and
    ``designs/`` are written, and reused (not remade) when the directory is resumed. Everything
    is made and checked in memory first and written only when all of it succeeded, ``campaign.json``
    last: a campaign refused during its preparation leaves nothing behind, and a folder without
    ``campaign.json`` holds no campaign (files left there are remade). A design point shared by
    several controllers (the single design's point and a schedule node) is designed once, so that
    those controllers fly the same law there.

    Returns
    -------
    dict
        ``trims`` {label: TrimPoint dict}, ``designs`` {controller: {label: design dict}} and
        ``references`` {label: ideal-model dict} (empty with ``reference = "design"`` or without
        commands).

    Raises
    ------
    CampaignError
        If ``out`` holds another campaign, a file of it is corrupted, or a property or signal the
        campaign names does not exist.
    """
    from ..flight.aircraft import load_aircraft
    from ..flight.trim import load_trim_point, trim
    from ..methods import method as method_entry
    from ..scenario import stem_of
    from ..smcdesign import SMCDesign

    say = say or (lambda *a: None)
    out = check_output_dir(out, "campaign output folder")
    meta_path = out / "campaign.json"
    fp = campaign.fingerprint()
    resumed = meta_path.exists()
    if resumed:
        meta = _cached(meta_path, "the campaign's definition")
        if not isinstance(meta, Mapping) or meta.get("fingerprint") != fp:
            other = meta if isinstance(meta, Mapping) else {}
            raise CampaignError(f"{out} holds results of another campaign definition ({other.get('source')}, "
                                f"fingerprint {str(other.get('fingerprint'))[:12]}, this one {fp[:12]}): use another "
                                "-o directory, or delete that one to start again")
    try:
        ac = load_aircraft(campaign.aircraft)
        ch = ac.channel(campaign.channel)
        controller_frames(campaign.controller_hz, ac.dt_s, CampaignError, option="flight.controller_hz")
    except FlightSmcError as exc:
        raise CampaignError(f"{campaign.source}: {exc}") from None
    writes: dict[Path, Any] = {}
    # Trims.
    trims_path = out / "trims.json"
    trims: dict[str, dict] = _cached(trims_path, "the campaign's trims") if resumed and trims_path.exists() else {}
    if not isinstance(trims, dict):
        raise CampaignError(f"{trims_path}: expected an object of trim points; delete that file to have it remade")
    needed = list(campaign.flight_points)
    for c in campaign.controllers:
        needed += [p for p in (c.design_point, *c.schedule) if p]
    missing = [p for p in dict.fromkeys(needed) if p not in trims]
    for p in missing:
        say(f"[{campaign.name}] trimming {ac.name} at {p}")
        trims[p] = trim(ac, p).to_dict()
    if missing:
        writes[trims_path] = trims
    tps = {}
    for k in dict.fromkeys(needed):
        try:
            tps[k] = load_trim_point(trims[k])
        except (FlightSmcError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CampaignError(f"{trims_path}: entry {k!r} is not a trim point ({type(exc).__name__}: {exc}); "
                                "delete that file to have it remade") from None
    # Designs: one file per (controller, flight point), the design that point is flown with.
    designs: dict[str, dict[str, dict]] = {}
    made: dict[tuple[str, str, str], Any] = {}  # (point, method, options) -> design, shared by controllers
    for c in campaign.controllers:
        folder = confined(out, "designs", plain_name(c.name, "controller name", CampaignError))
        files = {p: folder / f"{stem_of(p)}.json" for p in campaign.flight_points}
        if resumed and all(f.exists() for f in files.values()):
            designs[c.name] = {p: _cached(f, "a campaign design") for p, f in files.items()}
            loaded = {}
            for p, f in files.items():
                try:
                    loaded[p] = SMCDesign.from_dict(designs[c.name][p], source=str(f))
                except FlightSmcError as exc:
                    raise CampaignError(f"{exc}; delete that file to have it remade") from None
        else:
            loaded = _designs_for(campaign, c, tps, ac, say, made)
            designs[c.name] = {p: d.to_dict() for p, d in loaded.items()}
            writes.update({files[p]: designs[c.name][p] for p in files})
        for d in loaded.values():
            ac.check_fits(d.plant, campaign.channel, SimulationError)
            refusal = method_entry(d.method).exports
            if campaign.controller == "jsbsim-xml" and refusal is not None:
                raise CampaignError(f"{campaign.source}: controllers.{c.name}: flight.controller = 'jsbsim-xml' "
                                    f"flies the exported law, but {refusal}")
    # References: one ideal model per flight point, whatever the controller (module docstring).
    references: dict[str, dict] = {}
    if campaign.reference == "flight_point" and campaign.commands:
        refs_path = out / "references.json"
        references = _cached(refs_path, "the campaign's references") if resumed and refs_path.exists() else {}
        missing = [p for p in campaign.flight_points if p not in references]
        for p in missing:
            say(f"[{campaign.name}] reference (ideal model) at {p}")
            references[p] = reference_model(campaign, tps[p], ac)
        if missing:
            writes[refs_path] = references
        references = {p: references[p] for p in campaign.flight_points}
    _preflight(campaign, tps[campaign.flight_points[0]], ac, ch)
    # Everything made and checked: write it, the definition last.
    if not resumed:
        writes[meta_path] = {"format": "flightsmc.campaign/1", "name": campaign.name, "source": campaign.source,
                             "fingerprint": fp, "definition": campaign.definition()}
    for path, data in writes.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, data, "campaign file")
    return {"trims": trims, "designs": designs, "references": references}


def reference_model(campaign: Campaign, tp: Any, ac: Any) -> dict[str, Any]:
    """The ideal model every controller flown at ``tp`` follows, as plain data (JSON exact).

    :func:`~flightsmc.flight.closed_loop.default_ideal_model` of the channel linearised at ``tp``
    itself: the very model :func:`~flightsmc.flight.closed_loop.fly` builds by default for a design
    made at ``tp``. Only called for a campaign with commands (without, there is no ideal model).
    """
    from ..flight.closed_loop import FlightConfig, default_ideal_model
    from ..flight.linearise import linearise

    triple = linearise(tp, campaign.channel)
    cfg = FlightConfig(duration_s=campaign.duration_s, controller_hz=campaign.controller_hz,
                       commands=tuple(campaign.commands), tracked=campaign.tracked)
    try:
        model = default_ideal_model(triple, cfg, ac)
    except FlightSmcError as exc:
        raise CampaignError(f"{campaign.source}: reference at {tp.flight_point.label}: {exc}") from None
    return {"flight_point": tp.flight_point.label, "states": list(triple.states), "inputs": list(triple.inputs),
            "outputs": list(model.outputs), "tracked": list(model.tracked),
            **{k: np.asarray(getattr(model, k), dtype=float).tolist() for k in ("A_m", "B", "C", "L_x", "L_r")},
            **({} if model.B_r is None else {"B_r": np.asarray(model.B_r, dtype=float).tolist()})}


def load_reference(data: Mapping[str, Any]) -> Any:
    """The :class:`~flightsmc.ideal_model.IdealModel` of a :func:`reference_model` dict."""
    from ..ideal_model import IdealModel

    return IdealModel(**{k: np.array(data[k], dtype=float) for k in ("A_m", "B", "C", "L_x", "L_r")},
                      tracked=tuple(data["tracked"]), outputs=tuple(data["outputs"]),
                      B_r=np.array(data["B_r"], dtype=float) if "B_r" in data else None)


def _design_at(campaign: Campaign, c: ControllerSpec, tp: Any, say: Any, made: dict | None = None) -> Any:
    """``c``'s design at trim ``tp``, made at the rate it is flown (the runner holds each command for a whole
    number of JSBSim frames: ``controller_hz`` of a method that takes one, unless the options give it, as
    :func:`~flightsmc.scenario.run_scenario` does). A design ``made`` for the same point, method and options
    is reused."""
    from ..flight.linearise import linearise
    from ..scenario import design_for, options_for

    frames = controller_frames(campaign.controller_hz, tp.dt_s, CampaignError, option="flight.controller_hz")
    options = options_for(c.method, {"controller_hz": 1.0 / (frames * tp.dt_s)}) | dict(c.options)
    key = (tp.flight_point.label, c.method, json.dumps(options, sort_keys=True))
    if made is not None and key in made:
        return made[key]
    t0 = time.perf_counter()
    design = design_for(linearise(tp, campaign.channel), method=c.method, options=options)
    say(f"[{campaign.name}] {c.name}: {design.method} design at {tp.flight_point.label} "
        f"({time.perf_counter() - t0:.2f} s)")
    if made is not None:
        made[key] = design
    return design


def _designs_for(campaign: Campaign, c: ControllerSpec, tps: Mapping[str, Any], ac: Any, say: Any,
                 made: dict | None = None) -> dict[str, Any]:
    from ..schedule import build_schedule
    from ..smcdesign import load_design

    if c.design_file is not None:
        design = load_design(c.design_file)
        return dict.fromkeys(campaign.flight_points, design)
    if c.design_point is not None:
        design = _design_at(campaign, c, tps[c.design_point], say, made)
        return dict.fromkeys(campaign.flight_points, design)
    nodes = [(tps[p], _design_at(campaign, c, tps[p], say, made)) for p in c.schedule]
    try:
        schedule = build_schedule(nodes, variable=c.variable, mode=c.mode)
    except FlightSmcError as exc:
        raise CampaignError(f"{campaign.source}: controllers.{c.name}: {exc}") from None
    return {p: schedule.at(tps[p]) for p in campaign.flight_points}


def _preflight(campaign: Campaign, tp: Any, ac: Any, ch: Any) -> None:
    """Refuse, before any run, properties the model lacks and signals the channel lacks."""
    from ..flight.fdm import trimmed_session
    from ..flight.mass import MASS_PROPERTIES

    s = trimmed_session(tp, aircraft=ac)
    u = campaign.uncertainty
    props = [("flight.properties", p) for p in campaign.properties]
    props += [(f"uncertainty.{k}", p) for k in ("scale", "offset") for p in getattr(u, k)]
    if u.mass_delta_lbs is not None or u.cg_shift_in is not None:
        props += [("uncertainty.mass_delta_lbs/cg_shift_in", p) for p in MASS_PROPERTIES]
    for where, prop in props:
        if not s.has(prop):
            raise CampaignError(f"{campaign.source}: {where}: JSBSim model {ac.model!r} has no property {prop!r}")
    for key, pool in (("actuator_tau_s", ch.inputs), ("actuator_gain", ch.inputs), ("sensor_noise", ch.outputs),
                      ("sensor_bias", ch.outputs)):
        unknown = sorted(set(getattr(u, key)) - set(pool))
        if unknown:
            raise CampaignError(f"{campaign.source}: uncertainty.{key}: {unknown} are not signals of channel "
                                f"{campaign.channel!r} (it has {list(pool)})")
    for name in campaign.tracking_scale:
        if name not in ch.outputs:
            raise CampaignError(f"{campaign.source}: metrics.tracking_scale.{name}: not an output of channel "
                                f"{campaign.channel!r} ({list(ch.outputs)})")

