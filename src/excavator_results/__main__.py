"""``scripts/results``: regenerate the results page (``docs/results.md``, its figures and the
README's results table) from the shipped sweeps and benchmarks.

    scripts/results                 # the batch figures (about a minute), checked by the test command
    scripts/results --all           # also every benchmark and the live stack (about an hour on 2 cores)
    scripts/results --only NAME...  # those sections
    scripts/results --check         # recompute the batch figures and say what no longer matches the page
"""

from __future__ import annotations

import argparse
import sys

from excavator_common.cli import description
from excavator_results.page import ResultsError, check, write
from excavator_results.sections import SECTIONS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/results", description=description(__doc__))
    parser.add_argument("--all", action="store_true", help="also the measured sections: benchmarks and the live stack")
    parser.add_argument("--only", nargs="+", default=[], metavar="NAME", choices=[s.name for s in SECTIONS],
                        help="run only these sections")
    parser.add_argument("--check", action="store_true", help="compare the batch figures with the page; write nothing")
    options = parser.parse_args(argv)
    try:
        if options.check:
            problems = check(options.only or None)
            for problem in problems:
                print(f"error: {problem}", file=sys.stderr)
            print("the results page matches the code" if not problems else f"{len(problems)} problem(s)")
            return 1 if problems else 0
        done = write(options.only or None, ("batch", "measured") if options.all else ("batch",))
        print(f"wrote docs/results.md ({len(done)} section(s) run) and the README's results table")
        return 0
    except ResultsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
