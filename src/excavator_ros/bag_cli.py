"""``excavator-bag``: record, inspect, replay, repair, analyse and export rosbag2 (MCAP) bags.

    excavator-bag record -o BAG [--topics ...] [--regex RE] [--compression zstd] [--ros-args ...]
    excavator-bag info BAG
    excavator-bag summary BAG [-o summary.json]
    excavator-bag play BAG [--rate 2] [--start-offset 5] [--duration 10] [--loop] [--clock 100]
                           [--topics /machine/odom ...] [--regex RE] [--exclude RE] [--remap /a:=/b]
    excavator-bag recover BAG
    excavator-bag report BAG [-o DIR]
    excavator-bag compare BAG BAG... -o DIR
    excavator-bag export BAG [--format csv|parquet] [--topics ...] [-o DIR]

BAG is a bag folder or a bare ``.mcap`` file. Damaged input gives a message and whatever can be
read; exit code 2 for unusable input, 0 otherwise. ``summary`` prints a run's figures (and writes
them as JSON); ``report`` writes them with their plots as a document. (``excavator-record`` and
``excavator-bag-summary`` are the former names of ``record`` and ``summary``, kept for one
release.)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from excavator_bags.analysis import format_summary, summarize_bag
from excavator_bags.export import export
from excavator_bags.format import BagError
from excavator_bags.info import bag_info
from excavator_bags.reader import BagReader
from excavator_bags.recover import recover
from excavator_bags.report import write_report
from excavator_common.cli import add_output, description, subcommand
from excavator_ros import player, recorder


def _parser() -> argparse.ArgumentParser:
    usage = __doc__.split("\n\n")[1] if __doc__ else ""
    parser = argparse.ArgumentParser(prog="excavator-bag", description=description(__doc__),
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="examples:\n" + usage.replace("``", ""))
    sub = parser.add_subparsers(dest="command", required=True)
    subcommand(sub, "record", "record topics to a bag, as ros2 bag record (record --help for its options)")
    info = subcommand(sub, "info", "duration, start/end, topics with types, counts and rates")
    summary = subcommand(sub, "summary", "a run's figures from its bag: tracking error, per-direction delay and loss")
    summary.add_argument("bag", type=Path, help="bag folder (with metadata.yaml)")
    add_output(summary, "also write the figures as JSON to this file", old=("--json",))
    info.add_argument("bag", type=Path, help="bag folder, or one .mcap file")
    play = subcommand(sub, "play", "republish a bag with its original timing")
    play.add_argument("bag", type=Path, help="bag folder, or one .mcap file")
    play.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    play.add_argument("--start-offset", type=float, default=0.0, help="skip this many seconds of the bag")
    play.add_argument("--duration", type=float, default=None, help="play this many seconds of the bag")
    play.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    play.add_argument("--topics", nargs="+", default=[], help="play only these topics (and --regex matches)")
    play.add_argument("--regex", default="", help="play only topics matching this regex (and --topics)")
    play.add_argument("--exclude", default="", help="never play topics matching this regex")
    play.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO", help="publish a topic under another name")
    play.add_argument("--clock", type=float, default=0.0, metavar="HZ",
                      help="publish /clock at this rate for use_sim_time nodes (0 = off)")
    play.add_argument("--delay", type=float, default=0.2, help="seconds to wait after creating the publishers")
    play.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                      help="wait (up to 10 s) until every topic has N subscribers")
    rec = subcommand(sub, "recover", "make a bag readable after its recorder died (rebuilds files and metadata)")
    rec.add_argument("bag", type=Path, help="bag folder whose recorder died")
    report = subcommand(sub, "report", "metrics (JSON) and a Markdown/HTML report with figures")
    report.add_argument("bag", type=Path, help="bag folder, or one .mcap file")
    add_output(report, "output folder (default BAG/report)", old=("--out",))
    compare = subcommand(sub, "compare", "one report overlaying several runs")
    compare.add_argument("bags", type=Path, nargs="+", help="two or more bag folders or .mcap files")
    add_output(compare, "output folder", old=("--out",), required=True)
    export = subcommand(sub, "export", "topics to CSV or Parquet tables")
    export.add_argument("bag", type=Path, help="bag folder, or one .mcap file")
    export.add_argument("--format", choices=("csv", "parquet"), default="csv",
                        help="one CSV file or Parquet table per topic (default csv; parquet needs pyarrow)")
    export.add_argument("--topics", nargs="+", default=None, help="export only these topics (default: all)")
    add_output(export, "output folder (default BAG/export)", old=("--out",))
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["record"]:                  # the recorder, a node, parses its own command line
        return recorder.main(["excavator-bag record", *argv[1:]])
    options = _parser().parse_args(argv)
    try:
        if options.command == "summary":
            figures = summarize_bag(options.bag)
            print(format_summary(figures))
            if options.output:
                options.output.write_text(json.dumps(figures, indent=2))
        elif options.command == "info":
            reader = BagReader(options.bag)
            print(bag_info(reader).format())
            for problem in reader.problems:
                print(f"warning: {problem}", file=sys.stderr)
        elif options.command == "play":
            return player.main(options)
        elif options.command == "recover":
            result = recover(options.bag)
            for problem in result.problems:
                print(f"note: {problem}")
            if result.kept_originals is not None:
                print(f"recovered {result.messages} messages on {len(result.topics)} topics into {options.bag}; "
                      f"the original files are kept in {result.kept_originals}")
        elif options.command in ("report", "compare"):
            bags = [options.bag] if options.command == "report" else options.bags
            out = options.output or (options.bag / "report" if options.bag.is_dir() else options.bag.with_suffix(".report"))
            started = time.perf_counter()
            metrics = write_report(bags, out)
            print(f"wrote {out}/report.md, report.html, metrics.json and {len(metrics['figures'])} figures "
                  f"in {time.perf_counter() - started:.1f} s")
        else:
            out = options.output or (options.bag / "export" if options.bag.is_dir() else options.bag.with_suffix(".export"))
            written, problems = export(options.bag, out, options.format, set(options.topics) if options.topics else None)
            for problem in problems:
                print(f"warning: {problem}", file=sys.stderr)
            print(f"wrote {len(written)} {options.format} tables to {out}")
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _former(name: str, now: str) -> None:
    print(f"note: {name} is now '{now}' (the old name goes in the next release)", file=sys.stderr)


def record_main() -> int:
    """``excavator-record``, the former name of ``excavator-bag record``."""
    _former("excavator-record", "excavator-bag record")
    return recorder.main(prog="excavator-record")


def summary_main() -> int:
    """``excavator-bag-summary``, the former name of ``excavator-bag summary``."""
    _former("excavator-bag-summary", "excavator-bag summary")
    return main(["summary", *sys.argv[1:]])


if __name__ == "__main__":
    raise SystemExit(main())
