"""Every command's --help is clean text (a description, help for every argument and option) and
starts nothing; an option a command does not know is refused, before anything starts."""

from __future__ import annotations

import contextlib
import io
import re
import sys
import tomllib
from importlib.metadata import distribution, entry_points

import pytest

from conftest import REPO

ENTRY_POINTS = sorted(e.name for e in distribution("excavator-teleop").entry_points if e.group == "console_scripts")
SUBCOMMANDS = {"excavator-bag": ["record", "info", "summary", "play", "recover", "report", "compare", "export"],
               "excavator-trace": ["record", "info"], "excavator-sweep": ["report"],
               "excavator-console": ["mission", "dig", "arm-goal", "link", "estop", "release", "cancel", "drive", "web"]}
COMMANDS = [[name] for name in ENTRY_POINTS] + [[name, sub] for name, subs in SUBCOMMANDS.items() for sub in subs]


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


def _run(command: list[str], *extra: str) -> tuple[object, str, str]:
    """(exit code, stdout, stderr) of ``command extra``, through its installed entry point, in this
    process (the commands' imports are shared: a subprocess each took 20 s). It must exit through
    its argument parser: a command that started something instead would not return here."""
    script = next(e for e in entry_points(group="console_scripts") if e.name == command[0])
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exited:
        sys.argv = [command[0], *command[1:], *extra]
        script.load()()
    return exited.value.code, out.getvalue(), err.getvalue()


def _help(command: list[str]) -> tuple[object, str]:
    code, out, _ = _run(command, "--help")
    return code, out


def test_every_help_is_clean(monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")          # as in a terminal of 80 columns, wherever the test runs
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    outputs = {" ".join(cmd): _help(cmd) for cmd in COMMANDS}
    assert all(code == 0 for code, _ in outputs.values()), {c: code for c, (code, _) in outputs.items() if code != 0}
    found = {cmd: _problems(text) for cmd, (_, text) in outputs.items() if _problems(text)}
    assert not found, found


def test_every_entry_point_is_covered_and_refuses_an_unknown_option(monkeypatch):
    monkeypatch.setattr(sys, "argv", list(sys.argv))
    nodes = {"excavator-plant", "excavator-camera", "excavator-camera-receiver", "excavator-velocity-controller",
             "excavator-position-controller", "excavator-arm-controller", "excavator-network-emulator"}
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(ENTRY_POINTS) == set(declared) and nodes <= set(ENTRY_POINTS)
    for command in COMMANDS:                    # refused by its parser (exit 2, with its usage), nothing started
        code, _, err = _run(command, "--no-such-option")
        assert code == 2 and "usage:" in err and "error:" in err, (command, code, err)


@pytest.mark.parametrize("text, problem", [("usage: x\n\ndoes `things`\n", "reST backticks"),
                                           ("usage: x\n\ndoes\n\noptions:\n  --out OUT\n", "no help for '--out OUT'")])
def test_the_check_finds_what_it_looks_for(text, problem):
    assert problem in _problems(text)
