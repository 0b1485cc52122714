"""The ``robocert`` command line: parses arguments and calls the packages.

    robocert demo [--out DIR]                       models and the pipeline on the examples
    robocert certify FILE --out DIR [--set k=v]     certificate.json + report.md
    robocert plan TASK --out DIR [--set k=v]        trajectory.npz/.csv + plan.json
    robocert simulate TASK --out DIR [--set k=v]    simulation.npz/.json + plots

FILE is a robot file or a task file. Any :class:`robocert.errors.RobocertError`
is printed as one line on stderr and exits with code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from robocert.errors import RobocertError

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="robocert", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="the bundled examples, from model to verified controller")
    demo.add_argument("--robots", nargs="*", type=Path, default=None,
                      help="robot files to print (default: the PUMA 560 and the RR arm)")
    demo.add_argument("--out", type=Path, default=Path("out") / "demo",
                      help="output folder of the pipeline runs (default: out/demo)")
    demo.add_argument("--models-only", action="store_true",
                      help="only print the models, run no pipeline")

    for name, text in (("certify", "certify a robot (serial bounds or parallel domain)"),
                       ("plan", "plan a certified trajectory for a task"),
                       ("simulate", "simulate and verify a controller for a task")):
        cmd = sub.add_parser(name, help=text)
        cmd.add_argument("file", type=Path, help="robot file or task file (TOML)")
        cmd.add_argument("--out", type=Path, required=True, help="output folder")
        cmd.add_argument("--set", dest="overrides", action="append", default=[],
                         metavar="SECTION.KEY=VALUE", help="override a task setting")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 2 bad input or refused)."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "demo":
            from robocert.demo import run_demo

            run_demo(args.robots, None if args.models_only else args.out)
            return 0
        from robocert.io import check_output_dir
        from robocert.tasks import load_task

        check_output_dir(args.out)
        task = load_task(args.file, args.overrides)
        from robocert import stages

        getattr(stages, args.command)(task, args.out)
    except RobocertError as exc:
        print(f"robocert: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
