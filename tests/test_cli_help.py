"""Every command's --help is clean text: a description, and help for every argument and option."""

from __future__ import annotations

import contextlib
import io
import re
import sys
from importlib.metadata import entry_points

import pytest

COMMANDS = [["excavator-bag", *sub] for sub in ([], ["info"], ["play"], ["recover"], ["report"], ["compare"], ["export"])]
COMMANDS += [["excavator-trace", *sub] for sub in ([], ["record"], ["info"])]
COMMANDS += [["excavator-console", *sub] for sub in ([], *([c] for c in (
    "mission", "dig", "arm-goal", "link", "estop", "release", "cancel", "drive", "web")))]
COMMANDS += [[c] for c in ("excavator-data-rates", "excavator-batch", "excavator-record", "excavator-arm-compare",
                           "excavator-bag-summary", "excavator-foxglove", "excavator-sweep")]
COMMANDS += [["excavator-sweep", "report"]]


def _problems(text: str) -> list[str]:
    problems = ["reST backticks"] if "`" in text else []
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^  (\S.*?)(\s{2,}\S.*)?$", line)
        if m and not line.strip().startswith("{") and m.group(2) is None:
            following = lines[i + 1] if i + 1 < len(lines) else ""
            if not re.match(r"^\s{8,}\S", following):
                problems.append(f"no help for {line.strip()!r}")
    description = text.split("\n\n")[1] if "\n\n" in text else ""
    if not description.strip() or description.strip().startswith(("usage", "positional", "options")):
        problems.append("no description")
    return problems


def _help(command: list[str]) -> tuple[object, str]:
    """(exit code, stdout) of ``command --help``, through its installed entry point, in this process
    (the commands' imports are shared: a subprocess each took 20 s)."""
    script = next(e for e in entry_points(group="console_scripts") if e.name == command[0])
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exited:
        sys.argv = [command[0], *command[1:], "--help"]
        script.load()()
    return exited.value.code, out.getvalue()


def test_every_help_is_clean(monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")          # as in a terminal of 80 columns, wherever the test runs
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    outputs = {" ".join(cmd): _help(cmd) for cmd in COMMANDS}
    assert all(code == 0 for code, _ in outputs.values()), {c: code for c, (code, _) in outputs.items() if code != 0}
    found = {cmd: _problems(text) for cmd, (_, text) in outputs.items() if _problems(text)}
    assert not found, found


@pytest.mark.parametrize("text, problem", [("usage: x\n\ndoes `things`\n", "reST backticks"),
                                           ("usage: x\n\ndoes\n\noptions:\n  --out OUT\n", "no help for '--out OUT'")])
def test_the_check_finds_what_it_looks_for(text, problem):
    assert problem in _problems(text)
