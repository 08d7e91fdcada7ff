"""What the command-line tools share: their ``--help`` description from a module docstring."""

from __future__ import annotations

import argparse
import re
from typing import Any


def description(doc: str | None) -> str:
    """The first paragraph of a docstring as plain text for ``--help``: reST markup (``code``,
    :role:`target`) removed, lines joined, the command's own name in front dropped."""
    paragraph = (doc or "").strip().split("\n\n")[0]
    text = " ".join(line.strip() for line in paragraph.splitlines())
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text)
    text = text.replace("``", "").replace("`", "")
    text = re.sub(r"^[\w-]+( [A-Z]+)*\s*:\s+", "", text)          # "excavator-x BAG: does ..." -> "does ..."
    return text[:1].upper() + text[1:] if text else text


def subcommand(subparsers: Any, name: str, text: str) -> argparse.ArgumentParser:
    """A subcommand whose ``text`` is both its line in the command's help and its own description."""
    parser: argparse.ArgumentParser = subparsers.add_parser(name, help=text, description=text[:1].upper() + text[1:] + ".")
    return parser
