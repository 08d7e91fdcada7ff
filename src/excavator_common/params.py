"""Parameters: ROS parameter YAML files read without ROS, and the one way parameters become dataclasses.

The ROS nodes and the batch runner take their parameters from the same files
(``node_name: {ros__parameters: {...}}``); nested mappings become dotted names, as in ROS. A
node's configuration is a frozen dataclass whose fields are either plain values or further
dataclasses (a *group*, named by the field: ``loop.watchdog_timeout_s``). :func:`from_parameters`
builds it from a flat ``{dotted name: value}`` mapping, whether that mapping came from the files
(batch runner) or from the node's declared ROS parameters (nodes): one coercion, one set of
error messages.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

T = TypeVar("T")


class ParameterFileError(ValueError):
    """A parameter file or value is malformed; the message names the file and the key."""


# -- files -----------------------------------------------------------------------------------------

def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, sub in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), sub, out)
    else:
        out[prefix] = value


def read_yaml(path: Path, what: str, error: type[ValueError] = ParameterFileError) -> Any:
    """The YAML document in ``path``; an unreadable or malformed file raises ``error`` naming
    ``what`` (``parameter``, ``mission``, ``sweep``, ...) and the file."""
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise error(f"cannot read {what} file {path}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise error(f"{what} file {path} is not valid YAML: {exc}") from exc


def load_parameter_files(paths: Sequence[Path | str]) -> dict[str, dict[str, Any]]:
    """Parameters per node name from one or more files; later files override earlier ones."""
    merged: dict[str, dict[str, Any]] = {}
    for path in map(Path, paths):
        document = read_yaml(path, "parameter")
        if document is None:
            continue
        if not isinstance(document, dict):
            raise ParameterFileError(f"parameter file {path}: expected 'node_name: ros__parameters:'")
        for node, body in document.items():
            if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
                raise ParameterFileError(f"parameter file {path}: section {node!r} needs a "
                                         "'ros__parameters:' mapping")
            flat: dict[str, Any] = {}
            _flatten("", body["ros__parameters"], flat)
            merged.setdefault(str(node), {}).update(flat)
    return merged


def node_parameters(files: Mapping[str, Mapping[str, Any]], node_name: str) -> dict[str, Any]:
    """Parameters one node would receive: the ``/**`` wildcard section, then its own section."""
    params: dict[str, Any] = {}
    for section in ("/**", node_name, f"/{node_name}"):
        params.update(files.get(section, {}))
    return params


def sub_mapping(params: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """``{rest: value}`` for every ``prefix.rest`` entry."""
    dotted = f"{prefix}."
    return {k[len(dotted):]: v for k, v in params.items() if k.startswith(dotted)}


# -- dataclasses -----------------------------------------------------------------------------------

_HINTS: dict[type[Any], dict[str, Any]] = {}


def _hints(cls: type[Any]) -> dict[str, Any]:
    """The resolved field annotations of ``cls``, resolved once per class (resolving them was most
    of the cost of reading a node's parameters at start-up; callers only read the mapping)."""
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls)
    return hints


def _kind(hint: Any) -> Any:
    """The Python type a parameter of this annotation holds (``Literal[...]`` of strings is str)."""
    if typing.get_origin(hint) is Literal:
        return type(typing.get_args(hint)[0])
    return hint


def is_group(hint: Any) -> bool:
    """Whether a field annotation is a nested parameter group (a dataclass)."""
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def coerce(key: str, hint: Any, value: Any) -> Any:
    """``value`` as the field type ``hint`` expects; raises ParameterFileError naming ``key``.

    Integers are accepted for floats (YAML and ROS write ``1`` for ``1.0``), sequences of numbers
    for ``tuple[float, ...]``; nothing else is converted: a string is never read as a number.
    """
    kind = _kind(hint)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterFileError(f"{key} must be a number, got {value!r}")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterFileError(f"{key} must be an integer, got {value!r}")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise ParameterFileError(f"{key} must be true or false, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ParameterFileError(f"{key} must be a string, got {value!r}")
        return value
    if typing.get_origin(kind) is tuple:
        item = typing.get_args(kind)[0]
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ParameterFileError(f"{key} must be a list, got {value!r}")
        return tuple(coerce(f"{key}[{i}]", item, v) for i, v in enumerate(value))
    return value


def from_parameters(cls: type[T], params: Mapping[str, Any], prefix: str = "",
                    source: str = "parameters") -> T:
    """Build dataclass ``cls`` from ``params`` entries named ``prefix.<field>`` (groups recursively).

    Missing fields keep the dataclass defaults (the paper's values); an unknown name inside a
    group this class knows (``loop.watchdog_timout_s``) is refused, so that a typo cannot silently
    fall back to a default. Values are checked by the dataclass itself; its refusal is reported
    with the group's name.
    """
    dotted = f"{prefix}." if prefix else ""
    hints = _hints(cls)
    fields = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for name in fields:
        hint = hints[name]
        if is_group(hint):
            values[name] = from_parameters(hint, params, dotted + name, source)
        elif dotted + name in params:
            values[name] = coerce(dotted + name, hint, params[dotted + name])
    if prefix:
        known = {dotted + n for n in fields}
        groups = tuple(dotted + n + "." for n in fields if is_group(hints[n]))
        unknown = sorted(k for k in params if k.startswith(dotted) and k not in known and not k.startswith(groups))
        if unknown:
            raise ParameterFileError(f"{source}: unknown parameter {unknown[0]!r}; known in {prefix}: "
                                     f"{sorted(n for n in fields)}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ParameterFileError(f"{source}: {prefix or cls.__name__}: {exc}") from exc


def parameter_defaults(cls: type[Any], prefix: str = "") -> dict[str, Any]:
    """``{dotted name: default}`` for every field of ``cls`` (groups flattened)."""
    dotted = f"{prefix}." if prefix else ""
    hints = _hints(cls)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if is_group(hints[f.name]):
            out.update(parameter_defaults(hints[f.name], dotted + f.name))
        else:
            out[dotted + f.name] = f.default
    return out


def parameter_fields(cls: type[Any], prefix: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted name, annotation, default)`` of every plain field of ``cls`` (groups flattened)."""
    dotted = f"{prefix}." if prefix else ""
    hints = _hints(cls)
    out: list[tuple[str, Any, Any]] = []
    for f in dataclasses.fields(cls):
        if is_group(hints[f.name]):
            out += parameter_fields(hints[f.name], dotted + f.name)
        else:
            out.append((dotted + f.name, hints[f.name], f.default))
    return out


def accepted_range(cls: type[Any], name: str, default: float) -> tuple[float, float, bool]:
    """The range the checks of ``cls`` accept for the number field ``name`` (dotted), probed with
    the others at their defaults: (lower, upper, lower excluded); +/-inf where no bound shows."""
    def accepts(value: float) -> bool:
        try:
            from_parameters(cls, {name: value})
        except (ParameterFileError, ValueError, TypeError):
            return False
        return True

    lower, upper, open_lower = -math.inf, math.inf, False
    if not accepts(-1.0) and default >= 0.0:
        lower, open_lower = 0.0, not accepts(0.0)
    if default <= 1.0 and not accepts(1.5) and accepts(1.0):
        upper = 1.0
    return lower, upper, open_lower


# -- checks shared by every parameter dataclass -------------------------------------------------------
# Called from ``__post_init__`` with the field names to check; the message names the field and the
# value, and :func:`from_parameters` adds the group (``loop: watchdog_timeout_s must be ...``).

def _number(obj: object, name: str) -> float:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def require_finite(obj: object, *names: str) -> None:
    for name in names:
        _number(obj, name)


def require_positive(obj: object, *names: str) -> None:
    for name in names:
        if _number(obj, name) <= 0.0:
            raise ValueError(f"{name} must be > 0, got {getattr(obj, name)!r}")


def require_non_negative(obj: object, *names: str) -> None:
    for name in names:
        if _number(obj, name) < 0.0:
            raise ValueError(f"{name} must be >= 0, got {getattr(obj, name)!r}")


def require_choice(obj: object, name: str, choices: Sequence[object]) -> None:
    value = getattr(obj, name)
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
