"""The documentation: the README's links, nothing pointing outside the repository, and the results
page matching what today's code gives (the site itself is built with --strict by scripts/test)."""

from __future__ import annotations

import re
import subprocess

from conftest import REPO

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _tracked_text_files() -> list[str]:
    names = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    return [n for n in names if not n.endswith((".png", ".gz", ".mcap", ".jpg"))]


def test_the_readme_is_short_and_its_links_resolve():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) < 250
    targets = LINK.findall(text)
    assert len(targets) > 10
    for target in targets:
        if target.startswith(("http://", "https://", "#")):
            continue
        path = (REPO / target.split("#")[0]).resolve()
        assert path.is_file() and REPO in path.parents, f"README links to {target}, which is not a file of the repository"


def test_no_file_refers_to_a_path_outside_the_repository():
    outside = re.compile(r"\.\./shared|shared/(spec|reference)|\.\./\.\./|" + re.escape(str(REPO.parent) + "/"))
    found = []
    for name in _tracked_text_files():
        try:
            text = (REPO / name).read_text()
        except UnicodeDecodeError:
            continue
        found += [f"{name}: {m.group(0)}" for m in outside.finditer(text)]
        if name.endswith(".md"):
            for target in LINK.findall(text):
                if not target.startswith(("http://", "https://", "#", "mailto:")):
                    resolved = ((REPO / name).parent / target.split("#")[0]).resolve()
                    if REPO not in resolved.parents and resolved != REPO:
                        found.append(f"{name}: a link to {target}, outside the repository")
    assert not found, found


def test_the_results_page_says_what_the_code_gives():
    """Every batch figure of the results page recomputed (about 30 s), every claim of its prose
    checked against the figures, and the page and the README's results table against the records."""
    from excavator_results.page import check
    problems = check()
    assert not problems, "\n".join(problems)
