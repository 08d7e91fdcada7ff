"""``excavator-bag-summary BAG``: tracking error and per-direction packet figures of a run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from excavator_bags.analysis import format_summary, summarize_bag
from excavator_bags.format import BagError
from excavator_common.cli import description


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-bag-summary", description=description(__doc__))
    parser.add_argument("bag", type=Path, help="bag folder (with metadata.yaml)")
    parser.add_argument("--json", type=Path, help="also write the metrics as JSON to this file")
    options = parser.parse_args(argv)
    try:
        summary = summarize_bag(options.bag)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(format_summary(summary))
    if options.json:
        options.json.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
