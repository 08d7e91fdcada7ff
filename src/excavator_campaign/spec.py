"""Sweep files: one batch job run over axes of parameters, and the plan of runs they make.

A sweep file (YAML; examples in ``config/sweeps``)::

    name: data-rates                   # names the results folder (default: the file's name)
    job: base                          # base (the mission), arm (the dig cycle) or both
    params_files: [../excavator.yaml]  # relative to this file (default: config/excavator.yaml)
    mission: ../missions/default.yaml  # the base mission (default: config/missions/default.yaml)
    set:                               # the same value in every run
      network_emulator/uplink.topics: [odom]
    axes:                              # one column each, in this order
      data_rate_mbps:
        params: [network_emulator/channel.data_rate_mbps]
        values: [1, 2, 5.5, 11]
      seed:
        params: {network_emulator/uplink.channel.seed: 0, network_emulator/downlink.channel.seed: 1000}
        range: [1, 31]                 # start, stop (exclusive)[, step]
      payload_kg:
        params: [excavator_plant/arm.payload_kg]
        uniform: [0, 800]              # random draws: uniform, loguniform or integers [low, high]
      video:                           # named values, each setting parameters of its own
        values:
          off: {camera/camera.enabled: false}
          fixed: {camera/adaptation.enabled: false}
          adaptive: {camera/adaptation.enabled: true}
    sample: {runs: 50, seed: 0, cross: [seed]}   # instead of the full grid; needed for random draws
    bags: false                        # also write each run's bag (bags/run-NNNN)
    report: {metric: error_mean_m, x: data_rate_mbps, by: null}   # excavator-sweep report's defaults

A parameter is ``NODE/NAME``: a node of the stack (``excavator_plant``, ``velocity_controller``,
``position_controller``, ``arm_controller``, ``camera``, ``camera_receiver``,
``network_emulator``) and a parameter as its
parameter files name it; ``network_emulator/channel.NAME`` sets both directions' channel (a MANET
is one network for both); ``run/mission`` (a mission file) and ``run/max_duration_s`` [s] set the
run itself. ``params`` is a list (each gets the axis value) or a mapping to an offset added to it
(different seeds per direction from one axis) or to ``{scale: K, offset: B}`` (a jitter of 20 %
of the delay). An axis's ``values`` may instead map names to the parameters each sets (no
``params`` then): the column holds the name. The grid crosses every axis; a sample draws
``runs`` combinations (discrete axes uniformly among their values), crossed with the ``cross``
axes' every value, from ``seed``: the plan is the same on every machine.

:func:`plan` checks the whole file and every run's parameters before anything runs; a problem is
a :class:`SweepSpecError` naming the entry.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from excavator_base_control.mission import MissionError
from excavator_batch.config import DEFAULT_MISSION, DEFAULT_PARAMS, merged_parameters, stack_config
from excavator_common import names
from excavator_common.params import ParameterFileError, parameter_defaults, read_yaml
from excavator_sides.arm import ArmControllerConfig
from excavator_sides.camera import CameraConfig, CameraReceiverConfig
from excavator_sides.machine import PlantConfig, VelocityLoopConfig
from excavator_sides.remote import PositionControllerConfig
from network_emulator.channels import ChannelConfigError
from network_emulator.factory import DIRECTIONS, MODELS, parameters, radio_network
from network_emulator.ns3_engine import Ns3Params, require_ns3
from operator_console.mission import load_mission

JOBS = ("base", "arm", "both")
DRAWS = ("uniform", "loguniform", "integers")
NODE_CONFIGS: dict[str, type[Any]] = {names.PLANT: PlantConfig, names.VELOCITY_CONTROLLER: VelocityLoopConfig,
                                      names.POSITION_CONTROLLER: PositionControllerConfig,
                                      names.ARM_CONTROLLER: ArmControllerConfig, names.CAMERA: CameraConfig,
                                      names.CAMERA_RECEIVER: CameraReceiverConfig}
CHANNEL_PARAMETERS = frozenset({"model", *itertools.chain.from_iterable(c.__dataclass_fields__ for c in MODELS.values())})
RUN_SETTINGS = {"mission": str, "max_duration_s": float}
TOP_KEYS = {"name", "job", "params_files", "mission", "set", "axes", "sample", "bags", "report", "max_duration_s"}
DEFAULT_MAX_DURATION_S = 600.0


class SweepSpecError(ValueError):
    """The sweep file is wrong; the message names the file and the entry."""


@dataclass(frozen=True)
class Axis:
    """One swept quantity: its column name, the parameters it sets (with offsets), its values or
    its random draw."""

    name: str
    params: tuple[tuple[str, float, float], ...]      # (parameter, scale, offset): value * scale + offset
    values: tuple[Any, ...] = ()
    draw: tuple[str, float, float] | None = None      # (kind, low, high)
    named: dict[str, tuple[tuple[str, Any], ...]] | None = None   # value name -> (parameter, value) it sets


@dataclass(frozen=True)
class ReportDefaults:
    metric: str = "error_mean_m"
    x: str | None = None
    by: str | None = None


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep file."""

    path: Path
    name: str
    job: str
    params_files: tuple[Path, ...]
    mission: Path | None
    fixed: tuple[tuple[str, Any], ...]
    axes: tuple[Axis, ...]
    sample_runs: int | None = None
    sample_seed: int = 0
    cross: tuple[str, ...] = ()
    bags: bool = False
    max_duration_s: float = DEFAULT_MAX_DURATION_S
    report: ReportDefaults = ReportDefaults()


@dataclass(frozen=True)
class RunSpec:
    """One run, self-contained: what a worker on any machine needs (no files are read there)."""

    index: int
    key: str                                          # digest of everything the run depends on
    values: tuple[tuple[str, Any], ...]               # (axis, value) in axis order
    parameters: dict[str, dict[str, Any]]             # by node section, as merged from the files
    job: str
    waypoints: tuple[tuple[float, float], ...] | None
    max_duration_s: float
    bag_path: str | None = None


# -- the file ----------------------------------------------------------------------------------------

def _fail(spec_path: Path, entry: str, problem: str) -> SweepSpecError:
    return SweepSpecError(f"{spec_path}: {entry}: {problem}")


def _number(path: Path, entry: str, value: Any, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or (integer and not isinstance(value, int)):
        raise _fail(path, entry, f"expected {'an integer' if integer else 'a number'}, got {value!r}")
    if not math.isfinite(value):
        raise _fail(path, entry, f"expected a finite number, got {value!r}")
    return float(value)


def known_parameter(name: str) -> str | None:
    """Why ``NODE/NAME`` is not a parameter of the stack (None if it is one)."""
    node, sep, rest = name.partition("/")
    if not sep or not rest:
        return "a parameter is NODE/NAME, e.g. network_emulator/channel.data_rate_mbps"
    if node == "run":
        return None if rest in RUN_SETTINGS else f"run settings are {sorted(RUN_SETTINGS)}"
    if node in NODE_CONFIGS:
        known = parameter_defaults(NODE_CONFIGS[node])
        return None if rest in known else f"{node} has no parameter {rest!r}; known: {sorted(known)}"
    if node == names.NETWORK_EMULATOR:
        return _emulator_parameter(rest)
    return f"unknown node {node!r}; nodes: {sorted([*NODE_CONFIGS, names.NETWORK_EMULATOR, 'run'])}"


def _emulator_parameter(rest: str) -> str | None:
    if rest == "statistics_period_s":
        return None
    direction, _, what = rest.partition(".")
    if direction == "channel":
        direction, what = "uplink", rest
    if direction not in DIRECTIONS:
        return (f"network_emulator parameters are statistics_period_s, channel.NAME (both directions) or "
                f"uplink|downlink.(topics|scheduling|channel.NAME|rate_limit_hz.TOPIC|senders.TOPIC|classes.TOPIC|"
                f"queue_limits.CLASS), got {rest!r}")
    group, _, item = what.partition(".")
    if group in ("topics", "scheduling") and not item:
        return None
    if group in ("rate_limit_hz", "senders", "classes", "queue_limits") and item:
        return None
    if group == "channel" and item in CHANNEL_PARAMETERS:
        return None
    return f"network_emulator has no parameter {rest!r}; channel parameters: {sorted(CHANNEL_PARAMETERS)}"


def _transform(path: Path, entry: str, raw: Any) -> tuple[float, float]:
    """(scale, offset) of a parameter's mapping entry: an offset, or {scale: k, offset: b}."""
    if isinstance(raw, dict):
        unknown = sorted(set(raw) - {"scale", "offset"})
        if unknown:
            raise _fail(path, entry, f"unknown key(s) {unknown}; expected an offset or {{scale: K, offset: B}}")
        return (_number(path, f"{entry}.scale", raw.get("scale", 1.0)),
                _number(path, f"{entry}.offset", raw.get("offset", 0.0)))
    return 1.0, _number(path, entry, raw)


def _params(path: Path, entry: str, raw: Any) -> tuple[tuple[str, float, float], ...]:
    if isinstance(raw, str):
        raw = [raw]
    if isinstance(raw, list):
        triples = [(p, 1.0, 0.0) for p in raw]
    elif isinstance(raw, dict):
        triples = [(p, *_transform(path, f"{entry}.{p}", v)) for p, v in raw.items()]
    else:
        raise _fail(path, entry, "expected a parameter, a list of them, or a mapping of them to offsets")
    if not triples:
        raise _fail(path, entry, "names no parameter")
    for name, _, _ in triples:
        if not isinstance(name, str):
            raise _fail(path, entry, f"a parameter name must be a string, got {name!r}")
        why = known_parameter(name)
        if why:
            raise _fail(path, entry, why)
    return tuple(triples)


def _axis(path: Path, name: str, body: Any) -> Axis:
    entry = f"axes.{name}"
    if not isinstance(body, dict):
        raise _fail(path, entry, "expected a mapping with params and one of values, range, " + ", ".join(DRAWS))
    unknown = sorted(set(body) - {"params", "values", "range", *DRAWS})
    if unknown:
        raise _fail(path, entry, f"unknown key(s) {unknown}; known: params, values, range, {', '.join(DRAWS)}")
    if isinstance(body.get("values"), dict):
        return _named_axis(path, name, body)
    params = _params(path, f"{entry}.params", body.get("params", name))
    kinds = [k for k in ("values", "range", *DRAWS) if k in body]
    if len(kinds) != 1:
        raise _fail(path, entry, f"give exactly one of values, range, {', '.join(DRAWS)} (got {kinds or 'none'})")
    kind = kinds[0]
    raw = body[kind]
    if kind == "values":
        if not isinstance(raw, list) or not raw:
            raise _fail(path, f"{entry}.values", "an axis needs a non-empty list of values")
        values = tuple(raw)
    elif kind == "range":
        if not isinstance(raw, list) or len(raw) not in (2, 3):
            raise _fail(path, f"{entry}.range", "expected [start, stop] or [start, stop, step]")
        integer = all(isinstance(v, int) and not isinstance(v, bool) for v in raw)
        start, stop, step = (*(_number(path, f"{entry}.range", v) for v in raw), 1.0)[:3]
        if step <= 0:
            raise _fail(path, f"{entry}.range", f"step must be > 0, got {step:g}")
        count = math.ceil((stop - start) / step - 1e-9)
        if count <= 0:
            raise _fail(path, f"{entry}.range", f"[{start:g}, {stop:g}) is an empty axis")
        values = tuple(int(start) + i * int(step) if integer else round(start + i * step, 12) for i in range(count))
    else:
        if not isinstance(raw, list) or len(raw) != 2:
            raise _fail(path, f"{entry}.{kind}", "expected [low, high]")
        low, high = (_number(path, f"{entry}.{kind}", v, integer=kind == "integers") for v in raw)
        if not low < high or (kind == "loguniform" and low <= 0):
            raise _fail(path, f"{entry}.{kind}", f"needs low < high{' and low > 0' if kind == 'loguniform' else ''}, "
                                                  f"got [{low:g}, {high:g}]")
        return Axis(name, params, draw=(kind, low, high))
    for value in values:
        for param, scale, offset in params:
            if (scale, offset) != (1.0, 0.0) and (isinstance(value, bool) or not isinstance(value, int | float)):
                raise _fail(path, f"{entry}.params.{param}", f"a scale or offset needs numeric values, got {value!r}")
    return Axis(name, params, values=values)


def _named_axis(path: Path, name: str, body: dict[str, Any]) -> Axis:
    """An axis of named values, each a mapping of the parameters it sets."""
    entry = f"axes.{name}"
    if set(body) != {"values"}:
        raise _fail(path, entry, "an axis of named values has only values: {NAME: {NODE/PARAM: VALUE, ...}, ...}")
    named: dict[str, tuple[tuple[str, Any], ...]] = {}
    for label, settings in body["values"].items():
        if not isinstance(label, str):
            raise _fail(path, f"{entry}.values.{label}", f"a value's name must be text, got {label!r}: quote it "
                        "(YAML reads on, off, yes and no as true or false)")
        if not isinstance(settings, dict) or not settings:
            raise _fail(path, f"{entry}.values.{label}", "expected a mapping of parameters to values")
        for param in settings:
            why = known_parameter(str(param))
            if why:
                raise _fail(path, f"{entry}.values.{label}", why)
        named[str(label)] = tuple((str(k), v) for k, v in settings.items())
    if not named:
        raise _fail(path, f"{entry}.values", "an axis needs a non-empty list of values")
    return Axis(name, (), values=tuple(named), named=named)


def load_spec(path: Path | str) -> SweepSpec:
    """Read and check a sweep file (the runs' own parameters are checked by :func:`plan`)."""
    path = Path(path)
    document = read_yaml(path, "sweep", SweepSpecError)
    if not isinstance(document, dict):
        raise SweepSpecError(f"{path}: expected a mapping with job, axes, ... (see config/sweeps)")
    unknown = sorted(set(document) - TOP_KEYS)
    if unknown:
        raise _fail(path, unknown[0], f"unknown key; known: {sorted(TOP_KEYS)}")
    job = document.get("job", "base")
    if job not in JOBS:
        raise _fail(path, "job", f"expected one of {list(JOBS)}, got {job!r}")
    here = path.resolve().parent

    def file(entry: str, value: Any) -> Path:
        if not isinstance(value, str):
            raise _fail(path, entry, f"expected a file name, got {value!r}")
        resolved = (here / value).resolve()
        if not resolved.is_file():
            raise _fail(path, entry, f"no such file {resolved}")
        return resolved

    raw_files = document.get("params_files", [str(DEFAULT_PARAMS)])
    if not isinstance(raw_files, list) or not raw_files:
        raise _fail(path, "params_files", "expected a non-empty list of parameter files")
    params_files = tuple(file(f"params_files[{i}]", f) for i, f in enumerate(raw_files))
    mission = file("mission", document["mission"]) if "mission" in document else \
        DEFAULT_MISSION if job != "arm" else None
    fixed = document.get("set") or {}
    if not isinstance(fixed, dict):
        raise _fail(path, "set", "expected a mapping of NODE/NAME to values")
    for name in fixed:
        why = known_parameter(str(name))
        if why:
            raise _fail(path, f"set.{name}", why)
    axes_doc = document.get("axes")
    if not isinstance(axes_doc, dict) or not axes_doc:
        raise _fail(path, "axes", "a sweep needs at least one axis (a mapping of names to axes)")
    axes = tuple(_axis(path, str(name), body) for name, body in axes_doc.items())
    sample = document.get("sample")
    runs: int | None = None
    sample_seed = 0
    cross: tuple[str, ...] = ()
    if sample is not None:
        if not isinstance(sample, dict) or set(sample) - {"runs", "seed", "cross"} or "runs" not in sample:
            raise _fail(path, "sample", "expected {runs: N, seed: S, cross: [axis, ...]}")
        runs = int(_number(path, "sample.runs", sample["runs"], integer=True))
        sample_seed = int(_number(path, "sample.seed", sample.get("seed", 0), integer=True))
        cross = tuple(str(c) for c in sample.get("cross") or ())
        if runs < 1:
            raise _fail(path, "sample.runs", f"must be >= 1, got {runs}")
        missing = [c for c in cross if c not in {a.name for a in axes}]
        if missing:
            raise _fail(path, "sample.cross", f"names no axis: {missing}")
        drawn = [a.name for a in axes if a.draw and a.name in cross]
        if drawn:
            raise _fail(path, "sample.cross", f"{drawn[0]} draws random values and cannot be crossed")
    else:
        drawn = [a.name for a in axes if a.draw]
        if drawn:
            raise _fail(path, f"axes.{drawn[0]}", "random draws need sample: {runs: N} (a grid needs values)")
    report_doc = document.get("report") or {}
    if not isinstance(report_doc, dict) or set(report_doc) - {"metric", "x", "by"}:
        raise _fail(path, "report", "expected {metric: NAME, x: AXIS, by: AXIS}")
    for key in ("x", "by"):
        if report_doc.get(key) is not None and report_doc[key] not in {a.name for a in axes}:
            raise _fail(path, f"report.{key}", f"names no axis: {report_doc[key]!r}")
    bags = document.get("bags", False)
    if not isinstance(bags, bool):
        raise _fail(path, "bags", f"expected true or false, got {bags!r}")
    return SweepSpec(path=path, name=str(document.get("name", path.stem)), job=job, params_files=params_files,
                     mission=mission, fixed=tuple((str(k), v) for k, v in fixed.items()), axes=axes,
                     sample_runs=runs, sample_seed=sample_seed, cross=cross, bags=bags,
                     max_duration_s=_number(path, "max_duration_s",
                                            document.get("max_duration_s", DEFAULT_MAX_DURATION_S)),
                     report=ReportDefaults(str(report_doc.get("metric", "error_mean_m" if job != "arm" else "o3_mean_m")),
                                           report_doc.get("x", axes[0].name), report_doc.get("by")))


# -- the plan ----------------------------------------------------------------------------------------

def combinations(spec: SweepSpec) -> list[tuple[tuple[str, Any], ...]]:
    """Every run's axis values, in plan order: the grid (last axis fastest) or the sample."""
    if spec.sample_runs is None:
        grid = itertools.product(*(a.values for a in spec.axes))
        return [tuple(zip((a.name for a in spec.axes), combo)) for combo in grid]
    rng = np.random.default_rng(spec.sample_seed)
    drawn_axes = [a for a in spec.axes if a.name not in spec.cross]
    samples = []
    for _ in range(spec.sample_runs):
        samples.append({a.name: _draw(rng, a) for a in drawn_axes})
    crossed = [a for a in spec.axes if a.name in spec.cross]
    out = []
    for sample in samples:
        for combo in itertools.product(*(a.values for a in crossed)):
            values = {**sample, **dict(zip((a.name for a in crossed), combo))}
            out.append(tuple((a.name, values[a.name]) for a in spec.axes))
    return out


def _draw(rng: np.random.Generator, axis: Axis) -> Any:
    if axis.draw is None:
        return axis.values[int(rng.integers(len(axis.values)))]
    kind, low, high = axis.draw
    if kind == "integers":
        return int(rng.integers(int(low), int(high) + 1))
    if kind == "loguniform":
        return float(np.exp(rng.uniform(math.log(low), math.log(high))))
    return float(rng.uniform(low, high))


def _linear(value: Any, scale: float, offset: float) -> Any:
    """``value * scale + offset``, an integer for an integer value, scale and offset (seeds)."""
    out = value * scale + offset
    return int(out) if isinstance(value, int) and scale.is_integer() and offset.is_integer() else float(out)


def _assign(settings: dict[str, Any], name: str, value: Any) -> None:
    node, _, rest = name.partition("/")
    if node == names.NETWORK_EMULATOR and rest.startswith("channel."):
        for direction in DIRECTIONS:
            settings[f"{node}/{direction}.{rest}"] = value
    else:
        settings[name] = value


def run_key(parameters: Mapping[str, Any], job: str, waypoints: Sequence[tuple[float, float]] | None,
            max_duration_s: float) -> str:
    """The identity of a run: a digest of everything its result depends on (16 hex digits)."""
    text = json.dumps({"parameters": parameters, "job": job, "waypoints": waypoints, "max_duration_s": max_duration_s},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def plan(spec: SweepSpec, bags_dir: Path | None = None) -> list[RunSpec]:
    """Every run of the sweep with its full parameters, each checked as the batch runner will read
    them (a :class:`SweepSpecError` names the run and the problem)."""
    try:
        base = merged_parameters(spec.params_files)
    except ParameterFileError as exc:
        raise SweepSpecError(f"{spec.path}: params_files: {exc}") from exc
    source = ", ".join(map(str, spec.params_files))
    missions: dict[Path, tuple[tuple[float, float], ...]] = {}
    fixed: dict[str, Any] = {}
    for name, value in spec.fixed:
        _assign(fixed, name, value)
    axes = {a.name: a for a in spec.axes}
    runs = []
    for index, values in enumerate(combinations(spec)):
        settings = dict(fixed)
        for axis_name, value in values:
            axis = axes[axis_name]
            for param, scale, offset in axis.params:
                _assign(settings, param, value if (scale, offset) == (1.0, 0.0) else _linear(value, scale, offset))
            for param, setting in (axis.named or {}).get(value, ()):
                _assign(settings, param, setting)
        label = f"run {index} ({', '.join(f'{k}={v!r}' for k, v in values)})"
        parameters = {node: dict(section) for node, section in base.items()}
        run: dict[str, Any] = {"max_duration_s": spec.max_duration_s, "mission": spec.mission}
        for name, value in settings.items():
            node, _, rest = name.partition("/")
            if node == "run":
                run[rest] = value
            else:
                parameters.setdefault(node, {})[rest] = value
        try:
            config = stack_config(parameters, source)
            _check_channels(config.uplink.channel, config.downlink.channel)
            max_duration_s = float(run["max_duration_s"])
            if not max_duration_s > 0:
                raise ParameterFileError(f"run/max_duration_s must be > 0, got {max_duration_s!r}")
            waypoints = None
            if spec.job != "arm":
                mission = Path(run["mission"]) if isinstance(run["mission"], Path) else \
                    (spec.path.resolve().parent / str(run["mission"])).resolve()
                if mission not in missions:
                    missions[mission] = tuple(load_mission(mission, config.position.workspace).waypoints)
                waypoints = missions[mission]
        except (ParameterFileError, ChannelConfigError, MissionError, TypeError, ValueError) as exc:
            raise SweepSpecError(f"{spec.path}: {label}: {exc}") from exc
        key = run_key(parameters, spec.job, waypoints, max_duration_s)
        bag = str(bags_dir / f"run-{index:04d}") if bags_dir is not None and spec.bags else None
        runs.append(RunSpec(index, key, values, parameters, spec.job, waypoints, max_duration_s, bag))
    duplicates = len(runs) - len({r.key for r in runs})
    if duplicates:
        raise SweepSpecError(f"{spec.path}: {duplicates} run(s) repeat another's parameters exactly (an axis that "
                             "sets nothing the runs depend on?); give each run a distinct combination")
    return runs


def _check_channels(uplink: Mapping[str, Any], downlink: Mapping[str, Any]) -> None:
    """The channels as the factory will build them, without building them (no ns-3 starts here)."""
    up, down = parameters(uplink), parameters(downlink)
    radio_network(up, down)
    if isinstance(up, Ns3Params):
        require_ns3()
    for spec in (uplink, downlink):
        trace = spec.get("trace_file")
        if spec.get("model") == "trace" and trace and not Path(str(trace)).is_file():
            raise ChannelConfigError(f"trace_file {trace!r} does not exist")
