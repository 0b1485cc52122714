"""The ``robocert`` command line: parses arguments and calls the packages.

    robocert run TASK --out DIR [--set k=v]         every stage of the task + report.html
    robocert report DIR                             report.html again from DIR's files
    robocert show ROBOT...                          print the models (D, g, dg/dq, C)
    robocert demo [--out DIR]                       the RPDR circle task end to end
    robocert certify FILE --out DIR [--set k=v]     certificate.json + proofs + report.md
    robocert check DIR [--processes N]              verify the proofs of DIR's certificate
    robocert plan TASK --out DIR [--set k=v]        trajectory.npz/.csv + plan.json
    robocert simulate TASK --out DIR [--set k=v]    simulation.npz/.json + plots
    robocert sweep TASK --vary KEY=SPEC ... --out DIR   variants on Dask: sweep.parquet
                                                    + sweep.html

FILE is a robot file or a task file. Any :class:`robocert.errors.RobocertError`
is printed as one line on stderr and exits with code 2, without a traceback.
``robocert check`` exits with 0 when every proven bound is confirmed, 1 when a proof
fails and 3 when a proven bound has no proof (:mod:`robocert.pipeline.check`);
``plan`` and ``simulate`` with ``--require-checked`` first check the certificate in
``--out`` that way and refuse (exit 2) unless every bound is proven and confirmed (as
``require_checked = true`` in the task's ``[plan]`` or ``[simulate]`` section does,
for ``robocert run`` too).
The output folder is checked before any computation
(:func:`robocert.io.check_output_dir`). Ctrl-C (SIGINT) prints one line and
exits with 130, SIGTERM with 143; a stage interrupted before its commit leaves
the output folder as it was (:func:`robocert.io.output_dir`).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from robocert.errors import RobocertError

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="robocert", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="every stage a task has sections for, then report.html")
    run.add_argument("file", type=Path, help="task file or robot file (TOML)")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="SECTION.KEY=VALUE", help="override a task setting")
    report = sub.add_parser("report", help="render DIR/report.html again from DIR's files")
    report.add_argument("dir", type=Path, help="output folder of robocert run")
    show = sub.add_parser("show", help="print the models of robots (D, g, dg/dq, C)")
    show.add_argument("robots", nargs="+", type=Path, help="robot files or task files")

    demo = sub.add_parser("demo", help="the RPDR circle task, from certificate to verified "
                                       "controller (robocert run)")
    demo.add_argument("--robots", nargs="*", type=Path, default=None,
                      help="with --models-only: robot files to print (default: the PUMA 560 "
                           "and the RR arm)")
    demo.add_argument("--out", default=str(Path("out") / "demo"),
                      help="output folder of the run (default: out/demo)")
    demo.add_argument("--models-only", action="store_true",
                      help="only print the models, run no pipeline")

    for name, text in (("certify", "certify a robot (serial bounds or parallel domain)"),
                       ("plan", "plan a certified trajectory for a task"),
                       ("simulate", "simulate and verify a controller for a task")):
        cmd = sub.add_parser(name, help=text)
        cmd.add_argument("file", type=Path, help="robot file or task file (TOML)")
        cmd.add_argument("--out", required=True, help="output folder")
        cmd.add_argument("--set", dest="overrides", action="append", default=[],
                         metavar="SECTION.KEY=VALUE", help="override a task setting")
        if name != "certify":
            cmd.add_argument("--require-checked", action="store_true",
                             help="refuse unless every bound of the certificate in --out "
                                  "is proven and its proof confirmed (robocert check)")
    check = sub.add_parser("check", help="verify the proofs of a serial or domain certificate "
                                         "without searching (exit 0 confirmed, 1 failed, 3 "
                                         "no proof)")
    check.add_argument("dir", type=Path, help="output folder of robocert certify")
    check.add_argument("--processes", type=int, default=2,
                       help="worker processes re-evaluating the enclosures (default 2; the "
                            "outcome does not depend on it)")
    sweep = sub.add_parser("sweep", help="many variants of a task on a Dask cluster: "
                                         "sweep.parquet and sweep.html")
    sweep.add_argument("file", type=Path, help="task file (TOML)")
    sweep.add_argument("--vary", action="append", required=True, metavar="KEY=SPEC",
                       help="a task field (domain.zeta1) or robot-file field "
                            "(robot.link.2.mass, robot.chain.left.link.link3.a) and its "
                            "values: 0.3,0.5,0.7 | START:STOP:N | uniform(LOW,HIGH)*N; "
                            "several make a grid")
    sweep.add_argument("--zip", action="store_true",
                       help="zip the --vary items (same length) instead of a grid")
    sweep.add_argument("--seed", type=int, default=0,
                       help="seed of the random samples (default 0)")
    sweep.add_argument("--out", required=True, help="output folder")
    sweep.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="SECTION.KEY=VALUE", help="override a task setting of "
                                                         "every variant")
    sweep.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="an existing Dask scheduler (default: a local cluster)")
    sweep.add_argument("--workers", type=int, default=None,
                       help="worker processes of the local cluster (default: one per core)")
    sweep.add_argument("--retries", type=int, default=1,
                       help="resubmissions of a variant whose worker died (default 1)")
    sweep.add_argument("--best", default=None, metavar="min:COLUMN|max:COLUMN",
                       help="what the best variant is (default: by the task's stages)")
    return parser


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like Ctrl-C so that staging folders are removed."""


@contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while the command runs (main thread only)."""

    def handler(signum: int, frame: object) -> None:
        raise Terminated

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    """Run the command; returns its exit code (errors propagate as exceptions)."""
    from robocert.io import check_output_dir

    if args.command == "check":
        from robocert.pipeline.check import check_folder

        report = check_folder(args.dir, args.processes)
        print("\n".join(report.lines()))
        return report.exit_code

    if args.command == "demo":
        from robocert.demo import run_demo

        if not args.models_only:
            check_output_dir(args.out)
        run_demo(args.robots, None if args.models_only else Path(args.out))
        return 0
    if args.command == "show":
        from robocert.demo import show

        show(args.robots)
        return 0
    if args.command == "report":
        from robocert.pipeline.run import write_report

        print(f"report: {write_report(args.dir)}")
        return 0
    if args.command == "sweep":
        from robocert.pipeline.sweep import run_sweep

        check_output_dir(args.out)
        result = run_sweep(args.file, args.vary, Path(args.out), zip_=args.zip,
                           scheduler=args.scheduler, n_workers=args.workers,
                           retries=args.retries, seed=args.seed, overrides=args.overrides,
                           objective=args.best,
                           on_result=lambda row: print(f"{row['id']}: {row['status']}",
                                                       file=sys.stderr, flush=True))
        print("\n".join(result.summary))
        return 0
    from robocert.tasks import load_task

    check_output_dir(args.out)
    if args.command == "run":
        from robocert.pipeline.run import run_task

        outcome = run_task(load_task(args.file, args.overrides), Path(args.out))
        print("\n".join(outcome.summary))
        return 0
    task = load_task(args.file, args.overrides)
    for line in task.override_warnings(args.command):
        print(f"robocert: warning: {line}", file=sys.stderr)
    if getattr(args, "require_checked", False):
        from robocert.pipeline.check import require_checked

        require_checked(Path(args.out))
    from robocert import stages

    getattr(stages, args.command)(task, Path(args.out))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 2 bad input or refused, 130 Ctrl-C,
    141 stdout closed by its reader, 143 SIGTERM; ``check``: 1 a proof failed, 3 a proven
    bound without proof)."""
    try:
        with _sigterm_unwinds():
            args = build_parser().parse_args(argv)
            code = _run(args)
    except RobocertError as exc:
        print(f"robocert: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("robocert: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("robocert: terminated", file=sys.stderr)
        return 143
    except BrokenPipeError:
        # the reader of stdout went away (``robocert show ... | head``): stop quietly,
        # and keep Python from reporting the pipe again when it flushes at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
