"""Every command's --help is clean text: a description, and help for every argument and option."""

from __future__ import annotations

import re
import subprocess
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import REPO

BIN = REPO / ".venv" / "bin"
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


def test_every_help_is_clean():
    with ThreadPoolExecutor(4) as pool:
        outputs = list(pool.map(lambda cmd: subprocess.run([str(BIN / cmd[0]), *cmd[1:], "--help"], capture_output=True,
                                                           text=True, timeout=60), COMMANDS))
    found = {" ".join(cmd): _problems(out.stdout) for cmd, out in zip(COMMANDS, outputs) if _problems(out.stdout)}
    assert all(out.returncode == 0 for out in outputs)
    assert not found, found


@pytest.mark.parametrize("text, problem", [("usage: x\n\ndoes `things`\n", "reST backticks"),
                                           ("usage: x\n\ndoes\n\noptions:\n  --out OUT\n", "no help for '--out OUT'")])
def test_the_check_finds_what_it_looks_for(text, problem):
    assert problem in _problems(text)
