"""Writing the results page from its sections, and checking the committed page against the code.

Each section's figures go to ``docs/results/NAME.json`` (with the commit and the date they were
made on) beside its PNGs; ``docs/results.md`` and the README's results table are assembled from
those files alone, so either can be checked without running anything, and a batch section can be
recomputed and compared with what is committed (:func:`check`).
"""

from __future__ import annotations

import json
import re
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from excavator_results.sections import REPO, SECTIONS, Claim, Computed, Section, Values

DOCS = REPO / "docs"
FOLDER = DOCS / "results"
PAGE = DOCS / "results.md"
README = REPO / "README.md"
README_BEGIN, README_END = "<!-- results table: written by scripts/results -->", "<!-- end of the results table -->"
DEMO_BEGIN, DEMO_END = "<!-- demo summary: written by scripts/results -->", "<!-- end of the demo summary -->"
CONCLUSIONS_BEGIN, CONCLUSIONS_END = "<!-- conclusions: written by scripts/results -->", "<!-- end of the conclusions -->"
_FIELD = re.compile(r"\{([^{}:]+)(?::([^{}]*))?\}")


class ResultsError(RuntimeError):
    """The page cannot be written or does not match the code; the text says which section and what."""


def render(text: str, values: Values) -> str:
    """``text`` with every ``{name:spec}`` replaced by ``format(values[name], spec)``."""
    def field(match: re.Match[str]) -> str:
        name, spec = match.group(1), match.group(2) or ""
        if name not in values:
            raise ResultsError(f"the text {text[:60]!r}... cites {name!r}, which is not a figure of its section")
        return format(values[name], spec)
    return _FIELD.sub(field, text)


def commit() -> str:
    """The commit the working tree is on (``-dirty`` when it has changes)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True).stdout.strip()
    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("-dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def compute(section: Section, out: Path) -> dict[str, Any]:
    """Run one section into ``out``; the record its JSON file holds."""
    started = time.monotonic()
    result: Computed = section.compute(out)
    record = {"name": section.name, "title": section.title, "command": section.command, "kind": section.kind,
              "commit": commit(), "date": time.strftime("%Y-%m-%d"), "seconds": round(time.monotonic() - started, 1),
              "values": json.loads(json.dumps(result.values)), "markdown": result.markdown, "files": list(result.files)}
    false = [c.text[:80] for c in section.claims if not c.holds(record["values"])]
    if false:
        raise ResultsError(f"section {section.name}: the figures no longer support: {false}; change the claims "
                           "(in excavator_results/sections.py) to say what the figures say")
    return record


def load(section: Section) -> dict[str, Any]:
    path = FOLDER / f"{section.name}.json"
    if not path.is_file():
        raise ResultsError(f"{path.relative_to(REPO)} is missing: run scripts/results"
                           + (" --all" if section.kind == "measured" else ""))
    record: dict[str, Any] = json.loads(path.read_text())
    return record


def _claims(claims: Sequence[Claim], values: Values) -> str:
    return " ".join(render(c.text, values) for c in claims)


def page(records: dict[str, dict[str, Any]]) -> str:
    """The results page from the sections' records."""
    parts = ["# Results", "",
             "Every figure on this page is written by `scripts/results` from the command named under its heading. "
             "Batch figures come from the deterministic event clock: the test command recomputes them and fails when "
             "this page no longer matches the code. Measured figures (benchmarks, the live stack, on 2 cores) carry "
             "the commit and the date they were measured on; `scripts/results --all` measures them again.", ""]
    for section in SECTIONS:
        r = records[section.name]
        how = "batch, checked by the tests" if r["kind"] == "batch" else "measured"
        parts += [f"## {section.title}", "", f"`{r['command']}` ({how}; on {r['commit']}, {r['date']})", ""]
        if section.notes:
            parts += [section.notes, ""]
        if section.claims:
            parts += [_claims(section.claims, r["values"]), ""]
        parts += [r["markdown"].rstrip(), ""]
    return "\n".join(parts)


def readme_table(records: dict[str, dict[str, Any]]) -> str:
    rows = ["| result | today's figure | measured by |", "|---|---|---|"]
    for section in SECTIONS:
        if section.readme is not None:
            r = records[section.name]
            rows.append(f"| {section.title} | {section.readme(r['values'])} | `{r['command']}` |")
    return "\n".join([README_BEGIN, *rows, README_END])


def demo_block(records: dict[str, dict[str, Any]]) -> str:
    return "\n".join([DEMO_BEGIN, records["demo"]["markdown"].rstrip(), DEMO_END])


def conclusions_block(records: dict[str, dict[str, Any]]) -> str:
    """The claims of the sections the README states as conclusions, with their figures."""
    parts = [_claims(s.claims, records[s.name]["values"]) + f" ([{s.title}](docs/results.md#{_anchor(s.title)}))"
             for s in SECTIONS if s.in_readme]
    return "\n".join([CONCLUSIONS_BEGIN, *parts, CONCLUSIONS_END])


def _anchor(title: str) -> str:
    """The heading's anchor as MkDocs makes it."""
    return re.sub(r"[\s]+", "-", re.sub(r"[^\w\s-]", "", title.lower()).strip())


def _replaced(text: str, begin: str, end: str, block: str) -> str:
    if begin not in text or end not in text:
        raise ResultsError(f"README.md has no place for it (the lines {begin!r} ... {end!r})")
    head, rest = text.split(begin, 1)
    return head + block + rest.split(end, 1)[1]


def _readme(text: str, records: dict[str, dict[str, Any]]) -> str:
    """The README with its results table, the demo's summary and the conclusions written from the records."""
    text = _replaced(_replaced(text, README_BEGIN, README_END, readme_table(records)), DEMO_BEGIN, DEMO_END,
                     demo_block(records))
    return _replaced(text, CONCLUSIONS_BEGIN, CONCLUSIONS_END, conclusions_block(records))


def write(names: Sequence[str] | None = None, kinds: Sequence[str] = ("batch",), progress: bool = True) -> list[str]:
    """Run the sections named (default: every one of ``kinds``), then write the page and the README table."""
    FOLDER.mkdir(parents=True, exist_ok=True)
    chosen = [s for s in SECTIONS if (s.name in names if names else s.kind in kinds)]
    failed = []
    for section in chosen:
        if progress:
            print(f"[results] {section.name}: {section.command}", flush=True)
        try:
            record = compute(section, FOLDER)
        except (ResultsError, RuntimeError, OSError, subprocess.SubprocessError) as exc:
            failed.append(f"{section.name}: {exc}")        # the others still run; the page keeps its figures
            print(f"[results] {section.name} FAILED: {str(exc)[:500]}", flush=True)
            continue
        (FOLDER / f"{section.name}.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        if progress:
            print(f"[results] {section.name}: done in {record['seconds']} s", flush=True)
    if failed:
        raise ResultsError(f"{len(failed)} section(s) failed, the page was not written: " + "; ".join(failed)[:3000])
    records = {s.name: load(s) for s in SECTIONS}     # every section's figures, or ResultsError naming one
    PAGE.write_text(page(records))
    README.write_text(_readme(README.read_text(), records))
    return [s.name for s in chosen]


def check(names: Sequence[str] | None = None) -> list[str]:
    """What no longer matches: each batch section named (default: all) recomputed against its committed
    figures, every claim against them, and the page and the README table against the records."""
    problems: list[str] = []
    records: dict[str, dict[str, Any]] = {}
    for section in SECTIONS:
        try:
            records[section.name] = load(section)
        except ResultsError as exc:
            problems.append(str(exc))
    if problems:
        return problems
    for section in SECTIONS:
        if section.kind != "batch" or (names and section.name not in names):
            continue
        committed = records[section.name]
        with tempfile.TemporaryDirectory() as tmp:
            try:
                fresh = compute(section, Path(tmp))
            except ResultsError as exc:
                problems.append(str(exc))
                continue
        moved = {k: (committed["values"].get(k), v) for k, v in fresh["values"].items() if committed["values"].get(k) != v}
        moved |= {k: (v, None) for k, v in committed["values"].items() if k not in fresh["values"]}
        if moved:
            shown = ", ".join(f"{k}: the page says {a!r}, the code gives {b!r}" for k, (a, b) in list(moved.items())[:4])
            problems.append(f"section {section.name}: {len(moved)} figure(s) moved ({shown}); run scripts/results "
                            "and commit the page")
        elif fresh["markdown"] != committed["markdown"]:
            problems.append(f"section {section.name}: its table differs from the page's; run scripts/results")
    if PAGE.read_text() != page(records):
        problems.append("docs/results.md is not what its sections' records give; run scripts/results")
    if _readme(README.read_text(), records) != README.read_text():
        problems.append("README.md's results table or demo summary is not what the records give; run scripts/results")
    return problems
