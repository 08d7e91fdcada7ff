"""ROS parameter YAML files, read without ROS, and parameter groups mapped onto dataclasses.

The ROS nodes and the batch runner take their parameters from the same files
(``node_name: {ros__parameters: {...}}``); nested mappings become dotted names, as in ROS.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence, TypeVar

import yaml

T = TypeVar("T")


class ParameterFileError(ValueError):
    """A parameter file or value is malformed; the message names the file and the key."""


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, sub in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), sub, out)
    else:
        out[prefix] = value


def load_parameter_files(paths: Sequence[Path | str]) -> dict[str, dict[str, Any]]:
    """Parameters per node name from one or more files; later files override earlier ones."""
    merged: dict[str, dict[str, Any]] = {}
    for path in map(Path, paths):
        try:
            document = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise ParameterFileError(f"cannot read parameter file {path}: {exc.strerror}") from exc
        except yaml.YAMLError as exc:
            raise ParameterFileError(f"parameter file {path} is not valid YAML: {exc}") from exc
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


def dataclass_from_parameters(cls: type[T], params: Mapping[str, Any], prefix: str,
                              source: str = "parameters") -> T:
    """Build dataclass ``cls`` from ``params`` entries named ``prefix.<field>``.

    Missing fields keep the dataclass defaults (the paper's values); unknown ``prefix.*`` names
    are refused so that a typo cannot silently fall back to a default.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    dotted = f"{prefix}." if prefix else ""
    values: dict[str, Any] = {}
    for key, value in params.items():
        if not key.startswith(dotted):
            continue
        name = key[len(dotted):]
        if name not in fields:
            raise ParameterFileError(f"{source}: unknown parameter {key!r}; known: "
                                     f"{sorted(dotted + n for n in fields)}")
        default = fields[name].default
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        values[name] = value
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ParameterFileError(f"{source}: {exc}") from exc


def dataclass_defaults(cls: type[Any], prefix: str) -> dict[str, Any]:
    """``{prefix.field: default}`` for every field of dataclass ``cls``."""
    dotted = f"{prefix}." if prefix else ""
    return {dotted + f.name: f.default for f in dataclasses.fields(cls)}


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
