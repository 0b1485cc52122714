"""``robocert run TASK --out DIR``: every stage of a task in order, and one HTML report.

The stages a task has sections for run in the order of the data flow
(:data:`STAGES`): ``certify`` when the task has ``[certify]`` or ``[domain]``
or is a robot file, ``plan`` when it has ``[plan]``, ``simulate`` when it
has ``[simulate]``, each through :mod:`robocert.stages` (so each commits its
files on its own, :func:`robocert.io.output_dir`).

A stage's committed result is reused when its inputs are unchanged. Its
inputs are the ``source`` block of :mod:`robocert.provenance` for the robot
file and the task sections the stage depends on (:data:`STAGE_SECTIONS`), and
the SHA-256 that the folder's manifest records for the upstream files it reads
(:data:`UPSTREAM`). After each stage the run records both, with the SHA-256 of
the files the stage committed, in ``DIR/robocert.run.json`` (:data:`RUN_RECORD`,
committed like a stage file). A later run reruns a stage when there is no
record of it, when its inputs differ, or when one of its files is missing or
no longer matches the manifest or the record; a rerun stage writes new files,
so the stages after it see changed upstream digests and rerun too.

A failing stage stops the run with its error (the CLI prints it as one line
and exits 2); the stages that finished keep their committed files and record.
At the end the run writes ``DIR/report.html`` (:func:`write_report`), one
self-contained page rendered from the stage JSON files read back, and returns
the five-line summary (:func:`robocert.report.html.summary_lines`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robocert import stages
from robocert.errors import CertificateError, RobocertError, StageFileError, TaskFileError
from robocert.fields import load_toml
from robocert.io import (
    MANIFEST,
    output_dir,
    read_stage_json,
    verified_file,
    write_stage_json,
)
from robocert.planner.plan_section import PLAN_SECTIONS
from robocert.provenance import (
    CERTIFY_SECTIONS,
    check_source,
    file_sha256,
    parse_stage_bytes,
    source_block,
)
from robocert.report.html import ReportInputs, render_report, summary_lines
from robocert.tasks import Task, load_task

__all__ = ["STAGES", "STAGE_SECTIONS", "STAGE_FILES", "UPSTREAM", "RUN_RECORD", "REPORT",
           "RunOutcome", "stages_of", "stage_inputs", "run_task", "write_report",
           "read_report_inputs"]

#: The stages in the order of the data flow.
STAGES = ("certify", "plan", "simulate")
#: Task sections each stage's result depends on (besides the robot file).
STAGE_SECTIONS: dict[str, tuple[str, ...]] = {
    "certify": CERTIFY_SECTIONS, "plan": PLAN_SECTIONS, "simulate": ("simulate",)}
#: The JSON file each stage writes.
STAGE_FILES = {"certify": "certificate.json", "plan": "plan.json",
               "simulate": "simulation.json"}
#: Files of earlier stages that a stage reads from the output folder when present.
UPSTREAM: dict[str, tuple[str, ...]] = {
    "certify": (), "plan": ("certificate.json",),
    "simulate": ("certificate.json", "plan.json", "trajectory.npz")}
#: The run record: each stage's inputs and committed files.
RUN_RECORD = "robocert.run.json"
#: Format tag of the run record.
RUN_FORMAT = "robocert-run/1"
#: The HTML report.
REPORT = "report.html"
#: Files every stage rewrites (its section of the shared Markdown report), not a stage's own.
_SHARED = ("report.md",)


@dataclass
class RunOutcome:
    """What :func:`run_task` did: each stage ``"ran"`` or ``"reused"``, the report, summary."""

    dest: Path
    actions: dict[str, str] = field(default_factory=dict)
    report: Path | None = None
    summary: list[str] = field(default_factory=list)


def stages_of(task: Task) -> tuple[str, ...]:
    """The stages ``task`` has sections for, in order.

    Raises:
        TaskFileError: the task has none of [certify], [domain], [plan], [simulate].
    """
    names = []
    if task.path is None or task.has("certify") or task.has("domain"):
        names.append("certify")
    if task.has("plan"):
        names.append("plan")
    if task.has("simulate"):
        names.append("simulate")
    if not names:
        raise TaskFileError(task.source, "", "", "nothing to run: the task has none of the "
                            "sections [certify], [domain], [plan], [simulate]")
    return tuple(names)


# ------------------------------------------------------------------- manifest and record


def _manifest_files(dest: Path) -> dict[str, Any]:
    """The ``files`` of ``dest``'s manifest ({} when there is none or it is damaged)."""
    try:
        files = read_stage_json(dest / MANIFEST, committed=False).get("files")
    except StageFileError:
        return {}
    return dict(files) if isinstance(files, dict) else {}


def _manifest_sha(files: dict[str, Any], name: str) -> str | None:
    entry = files.get(name)
    return entry.get("sha256") if isinstance(entry, dict) else None


def _read_record(dest: Path) -> dict[str, Any]:
    """The stages of the run record of ``dest`` ({} when absent, damaged or not committed)."""
    if not (dest / RUN_RECORD).is_file():
        return {}
    try:
        doc = read_stage_json(dest / RUN_RECORD)
    except StageFileError:
        return {}
    found = doc.get("stages") if doc.get("format") == RUN_FORMAT else None
    return dict(found) if isinstance(found, dict) else {}


def _write_record(dest: Path, task: Task, record: dict[str, Any]) -> None:
    """Commit the run record (its own commit, so a later failure keeps it)."""
    doc = {"format": RUN_FORMAT, "task": None if task.path is None else str(task.path),
           "robot_file": str(Path(task.robot_path).resolve()),
           "stages": {name: record[name] for name in STAGES if name in record}}
    with output_dir(dest, stage="run") as staging:
        write_stage_json(staging / RUN_RECORD, doc)


def stage_inputs(task: Task, name: str, dest: Path) -> dict[str, Any]:
    """The inputs of stage ``name`` now: its ``source`` block and the upstream digests.

    ``upstream`` maps each file of :data:`UPSTREAM` that the manifest of ``dest``
    records to its SHA-256; a [simulate] ``trajectory`` file named by the task
    adds its own SHA-256.
    """
    files = _manifest_files(dest)
    upstream = {f: sha for f in UPSTREAM[name] if (sha := _manifest_sha(files, f))}
    if name == "simulate" and isinstance(task.sections.get("simulate", {}).get("trajectory"),
                                         str):
        base = task.path.parent if task.path is not None else Path(".")
        path = (base / task.sections["simulate"]["trajectory"]).resolve()
        upstream[f"trajectory:{path}"] = file_sha256(path) if path.is_file() else None
    return {"source": source_block(task, STAGE_SECTIONS[name]), "upstream": upstream}


def _why_rerun(task: Task, name: str, dest: Path, inputs: dict[str, Any],
               prev: Any) -> str | None:
    """Why stage ``name`` must run again (None: its committed result can be reused)."""
    if not isinstance(prev, dict) or not isinstance(prev.get("outputs"), dict):
        return "no earlier result in this folder"
    if prev.get("inputs") != inputs:
        return "its inputs changed"
    files = _manifest_files(dest)
    outputs: dict[str, Any] = prev["outputs"]
    if STAGE_FILES[name] not in outputs:
        return f"{STAGE_FILES[name]} was not committed"
    for fname, sha in outputs.items():
        try:
            verified_file(dest / fname)
        except StageFileError:
            return f"{fname} is missing or changed"
        if _manifest_sha(files, fname) != sha:
            return f"{fname} was replaced since"
    doc_path = dest / STAGE_FILES[name]
    try:
        doc = _stage_doc(doc_path)
    except StageFileError:
        return f"{doc_path.name} does not match its digest"
    if isinstance(doc.get("source"), dict):
        try:
            check_source(doc, task, doc_path)
        except CertificateError:
            return f"{doc_path.name} was computed for other settings"
    return None


def _committed_outputs(dest: Path) -> dict[str, str]:
    """SHA-256 of the files the last commit into ``dest`` wrote (shared files left out)."""
    try:
        man = read_stage_json(dest / MANIFEST, committed=False)
    except StageFileError:
        return {}
    files = man.get("files") if isinstance(man.get("files"), dict) else {}
    commit = man.get("commit") if isinstance(man.get("commit"), dict) else {}
    entries = commit.get("entries") if isinstance(commit.get("entries"), list) else []
    out = {}
    for name in entries:
        sha = _manifest_sha(files, name) if isinstance(name, str) else None
        if sha and name not in _SHARED:
            out[name] = sha
    return out


# ---------------------------------------------------------------------------- progress


class _LinesAbove:
    """``sys.stderr`` while the progress display is shown: each finished line (a warning)
    is printed above the display, and it is not a terminal, so the stages draw no
    progress bars of their own under it."""

    def __init__(self, console: Any) -> None:
        self.console = console
        self.pending = ""

    def write(self, text: str) -> int:
        self.pending += text
        while "\n" in self.pending:
            line, self.pending = self.pending.split("\n", 1)
            line = line.rsplit("\r", 1)[-1]
            if line.strip():
                self.console.print(line, markup=False, highlight=False, soft_wrap=True)
        return len(text)

    def flush(self) -> None:
        """Nothing is held but an unfinished line."""

    def isatty(self) -> bool:
        return False


@contextmanager
def _progress(names: tuple[str, ...],
              enabled: bool) -> Iterator[Callable[[str, str, str], None]]:
    """One progress display over the stages on stderr (a terminal only; else silent).

    Yields ``note(stage, state, why)``: ``state`` is ``"running"`` (``why``: the reason
    it runs), ``"ran"`` or ``"reused"``.
    """
    if not enabled:
        yield lambda stage, state, why="": None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
    )

    console = Console(file=sys.stderr)
    with Progress(SpinnerColumn(), TextColumn("{task.description:<28}"), BarColumn(),
                  MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                  redirect_stdout=False, redirect_stderr=False) as bar, \
            redirect_stderr(_LinesAbove(console)):  # type: ignore[type-var]
        tid = bar.add_task("robocert run", total=len(names))
        started: dict[str, float] = {}

        def note(stage: str, state: str, why: str = "") -> None:
            if state == "running":
                started[stage] = time.perf_counter()
                console.print(f"{stage}: running ({why})")
                bar.update(tid, description=f"{stage}: running")
                return
            took = time.perf_counter() - started.get(stage, time.perf_counter())
            text = "reused (inputs unchanged)" if state == "reused" else f"done in {took:.1f} s"
            console.print(f"{stage}: {text}")
            bar.update(tid, advance=1, description=f"{stage}: {state}")

        yield note
        bar.update(tid, description="done")


# --------------------------------------------------------------------------------- run


_RUNNERS: dict[str, Callable[[Task, Path], Any]] = {
    "certify": lambda task, out: stages.certify(task, out),
    "plan": lambda task, out: stages.plan(task, out),
    "simulate": lambda task, out: stages.simulate(task, out),
}


def run_task(task: Task, dest: str | Path, *, progress: bool | None = None) -> RunOutcome:
    """Run (or reuse) every stage of ``task`` into ``dest``, then write report.html.

    Args:
        task: the task (overrides applied).
        dest: the output folder.
        progress: show the progress display; None: when stderr is a terminal.

    Raises:
        RobocertError: the error of the first stage that fails (the stages before it
            stay committed, with their record).
    """
    dest = Path(dest)
    names = stages_of(task)
    outcome = RunOutcome(dest)
    record = _read_record(dest) if dest.is_dir() else {}
    enabled = sys.stderr.isatty() if progress is None else progress
    with _progress(names, enabled) as note:
        for name in names:
            inputs = stage_inputs(task, name, dest)
            why = _why_rerun(task, name, dest, inputs, record.get(name))
            if why is None:
                outcome.actions[name] = "reused"
                note(name, "reused", "")
                continue
            note(name, "running", why)
            _RUNNERS[name](task, dest)
            record[name] = {"inputs": inputs, "outputs": _committed_outputs(dest)}
            _write_record(dest, task, record)
            outcome.actions[name] = "ran"
            note(name, "ran", "")
    outcome.report = write_report(dest)
    inputs_now = read_report_inputs(dest)
    outcome.summary = summary_lines(inputs_now, str(outcome.report))
    return outcome


# ------------------------------------------------------------------------------ report


def _stage_doc(path: Path) -> dict[str, Any]:
    """A stage JSON file read back and checked against the folder's manifest (and against
    its own ``digest`` block when it has one, :func:`robocert.io.read_stage_json`)."""
    doc = parse_stage_bytes(path, verified_file(path).read_bytes())
    if "digest" in doc:
        return dict(read_stage_json(path))
    return doc


def _figure(dest: Path, name: Any, figures: dict[str, bytes]) -> None:
    if isinstance(name, str) and name and name not in figures:
        figures[name] = verified_file(dest / name).read_bytes()


def _run_doc(dest: Path) -> dict[str, Any]:
    """The run record of ``dest`` ({} when there is none)."""
    return dict(read_stage_json(dest / RUN_RECORD)) if (dest / RUN_RECORD).is_file() else {}


def _robot_file(dest: Path, docs: dict[str, dict[str, Any]]) -> Path | None:
    """The robot file of the folder's results: run record, else a source block, else the task."""
    if isinstance(_run_doc(dest).get("robot_file"), str):
        return Path(_run_doc(dest)["robot_file"])
    for doc in docs.values():
        src = doc.get("source")
        if isinstance(src, dict) and isinstance(src.get("robot_file"), str):
            return Path(src["robot_file"])
    for doc in docs.values():
        if isinstance(doc.get("task"), str) and Path(doc["task"]).is_file():
            try:
                return Path(load_task(doc["task"]).robot_path)
            except RobocertError:
                continue
    return None


def read_report_inputs(dest: str | Path) -> ReportInputs:
    """Everything report.html shows, read back from the committed files of ``dest``.

    Raises:
        StageFileError: no stage JSON file in ``dest``, or one (or a figure it names)
            missing, edited or not recorded in the manifest.
    """
    dest = Path(dest)
    docs = {stage: _stage_doc(dest / fname) for stage, fname in STAGE_FILES.items()
            if (dest / fname).is_file()}
    if not docs:
        raise StageFileError(dest, "", "", "no certificate.json, plan.json or simulation.json "
                             "in this folder; run robocert run TASK --out "
                             f"{dest} first")
    figures: dict[str, bytes] = {}
    cert = docs.get("certify")
    if cert is not None:
        plots = cert.get("plots")
        for png in (plots.values() if isinstance(plots, dict) else plots or []):
            _figure(dest, png, figures)
        if "c1" in cert and _manifest_sha(_manifest_files(dest), "domain_manifold.png"):
            _figure(dest, "domain_manifold.png", figures)
    for stage in ("plan", "simulate"):
        for png in (docs.get(stage) or {}).get("plots") or []:
            _figure(dest, png, figures)
    robot_file = _robot_file(dest, docs)
    params = None
    if robot_file is not None and robot_file.suffix == ".toml" and robot_file.is_file():
        params = load_toml(robot_file)
    return ReportInputs(certificate=cert, plan=docs.get("plan"),
                        simulation=docs.get("simulate"), figures=figures,
                        robot_file=None if robot_file is None else str(robot_file),
                        robot_params=params, task=_run_doc(dest).get("task"))


def write_report(dest: str | Path) -> Path:
    """Render ``dest/report.html`` from the folder's committed files; returns its path."""
    dest = Path(dest)
    page = render_report(read_report_inputs(dest))
    with output_dir(dest, stage="report") as staging:
        (staging / REPORT).write_text(page, encoding="utf-8")
    return dest / REPORT
