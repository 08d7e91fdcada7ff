"""What the command-line tools share: their ``--help`` description from a module docstring, the
split of a command line at ``--ros-args``, and the command line of a node."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from excavator_common.params import parameter_fields


def description(doc: str | None) -> str:
    """The first paragraph of a docstring as plain text for ``--help``: reST markup (``code``,
    :role:`target`) removed, lines joined, the command's own name in front dropped."""
    paragraph = (doc or "").strip().split("\n\n")[0]
    text = " ".join(line.strip() for line in paragraph.splitlines())
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text)
    text = text.replace("``", "").replace("`", "")
    text = re.sub(r"^[\w-]+( [A-Z]+)*\s*:\s+", "", text)          # "excavator-x BAG: does ..." -> "does ..."
    return text[:1].upper() + text[1:] if text else text


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the command's own arguments after the program name, ``--ros-args`` and what follows)."""
    argv = list(argv)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[1:i], argv[i:]
    return argv[1:], []


def node_command_line(prog: str, doc: str | None, config: type[Any] | None, argv: Sequence[str] | None = None,
                      parameters: str = "") -> list[str]:
    """The arguments for rclpy of a node started as ``prog``: ``--help`` answered (exit 0), and an
    option of its own that it does not know refused (exit 2), before anything starts. Its help
    names the parameter groups of ``config`` (or ``parameters``, for a node without one)."""
    argv = list(sys.argv if argv is None else argv)
    own, ros = split_ros_args(argv)
    if config is not None:
        groups = sorted({name.split(".")[0] for name, _, _ in parameter_fields(config)})
        parameters = "its parameter groups: " + ", ".join(groups) + " (config/excavator.yaml lists every one)"
    parser = argparse.ArgumentParser(prog=prog, description=description(doc), epilog=(
        "ROS arguments follow --ros-args, e.g. --ros-args --params-file config/excavator.yaml -p NAME:=VALUE; "
        + parameters + ". The launch scripts in scripts/ start it with the stack's parameter files."))
    parser.parse_args(own)
    return [argv[0], *ros]


class _OldSpelling(argparse.Action):
    """An option's former name: still accepted for one release, with a warning naming the new one."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(f"warning: {option_string} is now -o/--output (the old spelling goes in the next release)",
              file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_output(parser: argparse.ArgumentParser, help: str, old: Sequence[str] = (), **kwargs: Any) -> None:
    """The one output option of every command, ``-o/--output PATH``; ``old`` spellings (``--out``,
    ``--bag``) are still accepted, with a warning, and not shown in the help."""
    parser.add_argument("-o", "--output", type=Path, help=help, **kwargs)
    for name in old:
        parser.add_argument(name, dest="output", type=Path, action=_OldSpelling, help=argparse.SUPPRESS)


def subcommand(subparsers: Any, name: str, text: str) -> argparse.ArgumentParser:
    """A subcommand whose ``text`` is both its line in the command's help and its own description."""
    parser: argparse.ArgumentParser = subparsers.add_parser(name, help=text, description=text[:1].upper() + text[1:] + ".")
    return parser
