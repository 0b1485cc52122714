"""``robocert sweep TASK --vary KEY=SPEC ... --out DIR``: many variants of one task on Dask.

:func:`run_sweep` parses and checks every ``--vary`` item first
(:func:`robocert.pipeline.sweep_spec.plan_sweep`), then writes each variant's
inputs to ``DIR/variants/<id>/`` (``task.toml`` naming ``robot.toml`` beside
it) and runs the variants on a Dask cluster (``dask.distributed``): by default
an embedded :class:`distributed.LocalCluster` with one single-threaded worker
process per core and no dashboard; ``scheduler="tcp://HOST:PORT"`` (or a
:class:`distributed.Client`) uses an existing cluster, whose workers must see
``DIR`` at the same path.

A variant runs every stage of its task (:func:`robocert.pipeline.run.run_task`,
so through :mod:`robocert.stages`) into ``DIR/variants/<id>/out`` and then
commits ``DIR/variants/<id>/result.json`` (its row: certificate numbers, plan
duration, simulation verdict, status), like a stage's file (manifest and
digest, :mod:`robocert.io`). Rows stream into ``DIR/sweep.parquet``
(:data:`TABLE`, rewritten atomically after each result, sorted by id) as
variants finish.

Failures. A stage that refuses (a :class:`robocert.errors.RobocertError` other
than an unwritable or damaged output folder: an unreachable path, a refused
domain, gains that break a certified condition, ...) is the variant's answer: its row says
``failed: <message>`` and it is committed like a success. Anything else (a
worker process that dies, an unexpected exception) is recorded with its reason
and submitted again, at most ``retries`` more times; its last row is kept,
uncommitted, so that the next run tries it again. Every variant has exactly one
row.

Resuming. A variant whose ``result.json`` is committed, names the same inputs
(SHA-256 of its task and robot bytes) and, for a success, whose stage files
still match the manifest of its ``out`` folder (:func:`robocert.io.check_stage`)
is not run again; a sweep stopped at any point (Ctrl-C, a killed client) and
started again runs only the rest, and gives the same table.

At the end :func:`robocert.report.sweep.write_sweep_report` writes
``DIR/sweep.html`` and the PNGs of the certified quantities against the
varied parameters, with the best variant named.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robocert.errors import OutputError, RobocertError, StageFileError, TaskFileError
from robocert.io import (
    MANIFEST,
    check_output_dir,
    check_stage,
    output_dir,
    read_stage_json,
    write_json,
    write_stage_json,
)
from robocert.pipeline.run import STAGE_FILES, run_task
from robocert.pipeline.sweep_spec import (
    TASK_FILE,
    SweepPlan,
    Variant,
    plan_sweep,
    variant_digest,
)
from robocert.report.sweep import (
    Objective,
    best_row,
    default_objective,
    parse_objective,
    write_sweep_report,
)
from robocert.tasks import load_task

__all__ = ["SweepResult", "run_sweep", "run_variant", "sweep_client", "variant_numbers",
           "sweep_columns", "TABLE", "RESULT", "VARIANTS", "DEFINITION", "CLUSTER_CONFIG"]

#: The table of results, one row per variant.
TABLE = "sweep.parquet"
#: A variant's committed row, in its folder.
RESULT = "result.json"
#: Folder of the variants inside the sweep's folder.
VARIANTS = "variants"
#: The sweep's definition (vary items, seed, variant ids).
DEFINITION = "sweep.json"
#: Format tag of result.json.
RESULT_FORMAT = "robocert-sweep-result/1"

#: Dask settings of the embedded LocalCluster (an existing cluster keeps its own).
CLUSTER_CONFIG: dict[str, Any] = {
    # A dead worker comes back as a failed future at once, so that `retries` counts
    # every attempt.
    "distributed.scheduler.allowed-failures": 0,
    # Worker processes may start processes of their own.
    "distributed.worker.daemon": False,
    # The C library's allocator as in one process. Dask starts its workers with
    # MALLOC_TRIM_THRESHOLD_=65536, and setting it also freezes glibc's mmap threshold at
    # 128 KiB (mallopt(3)), so every large numpy temporary of the interval proofs is mapped
    # and unmapped again: 15 to 25 times the page faults of one process per RPDR domain
    # certificate and 0.3 to 0.5 s more system time (benchmarks/sweep.py). A value already
    # in the environment is kept (set by the user, or by an earlier Dask cluster of the
    # same process, whose nannies write their settings into os.environ).
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # No sampling profiler (a thread walking the task's stack every 10 ms) and slower
    # monitors: an idle cluster of 2 workers (client, scheduler and nannies included) takes
    # some 11 % of one core with the defaults, 1.6 % with these.
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}

#: Columns of each stage (certify: by robot kind) and their Arrow types.
_STAGE_COLUMNS: dict[str, list[tuple[str, str]]] = {
    "certify:closed_chain": [("c1", "float"), ("c2", "float"), ("r", "float"), ("m", "int"),
                             ("r_restart", "float"), ("Ti_max", "float")],
    "certify:serial": [("beta", "float"), ("gamma", "float")],
    "plan": [("plan_duration", "float"), ("plan_verified", "bool"), ("v_max", "float")],
    "simulate": [("verdict", "str"), ("within_guarantee", "bool"),
                 ("tracking_error_max", "float"), ("tracking_error_rms", "float"),
                 ("steady_state_error", "float")],
}
#: Columns every row has after the numbers.
_TAIL = [("status", "str"), ("digest", "str"), ("attempts", "int"), ("time_s", "float")]


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        out_dir: the sweep's folder.
        table: the rows (a :class:`pandas.DataFrame`, sorted by id).
        parquet: ``DIR/sweep.parquet``.
        html: ``DIR/sweep.html`` (None: not written).
        best: the best variant's row (None: no variant qualifies).
        objective: what "best" means.
        ran, skipped, failed: variant ids run now, reused from an earlier run, failed.
    """

    out_dir: Path
    table: Any
    parquet: Path
    html: Path | None
    best: dict[str, Any] | None
    objective: Objective | None
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)

    @property
    def summary(self) -> list[str]:
        """A few lines for the terminal."""
        n = len(self.table)
        lines = [f"sweep: {n} variants ({len(self.ran)} run, {len(self.skipped)} reused, "
                 f"{len(self.failed)} failed)", f"table: {self.parquet}"]
        if self.best is not None and self.objective is not None:
            value = self.best.get(self.objective.column)
            lines.append(f"best: {self.best['id']} ({self.objective.text} = {value:.6g}), "
                         f"{self.out_dir / VARIANTS / self.best['id'] / 'out' / 'report.md'}")
        if self.html is not None:
            lines.append(f"report: {self.html}")
        return lines


# --------------------------------------------------------------------------- the rows


def sweep_columns(plan: SweepPlan) -> list[tuple[str, str]]:
    """(name, type) of the table's columns: id, varied keys, numbers, status and timing."""
    cols = [("id", "str")]
    for item in plan.items:
        kinds = {type(v) for v in item.values}
        kind = ("bool" if kinds == {bool} else "str" if str in kinds
                else "int" if kinds == {int} else "float")
        cols.append((item.key, kind))
    for stage in plan.stages:
        cols += _STAGE_COLUMNS[f"certify:{plan.robot_kind}" if stage == "certify" else stage]
    return cols + _TAIL


def _value(doc: dict[str, Any] | None, *path: str) -> Any:
    node: Any = doc
    for part in path:
        if not isinstance(node, dict):
            return None
        node = node.get(part)
    if isinstance(node, float) and not math.isfinite(node):
        return None
    return node


def _doc(out: Path, name: str) -> dict[str, Any] | None:
    path = out / name
    return dict(read_stage_json(path)) if path.is_file() else None


def variant_numbers(out: str | Path) -> dict[str, Any]:
    """The numbers of a variant's committed stage files in ``out`` (missing: None)."""
    out = Path(out)
    cert, plan, sim = (_doc(out, STAGE_FILES[s]) for s in ("certify", "plan", "simulate"))
    return {
        "c1": _value(cert, "c1", "value"), "c2": _value(cert, "c2", "value"),
        "r": _value(cert, "r"), "m": _value(cert, "m"),
        "r_restart": _value(cert, "restart", "r"), "Ti_max": _value(cert, "Ti_max"),
        "beta": _value(cert, "bounds", "beta", "value"),
        "gamma": _value(cert, "bounds", "gamma", "value"),
        "plan_duration": _value(plan, "duration"), "plan_verified": _value(plan, "verified"),
        "v_max": _value(plan, "v_max"),
        "verdict": _value(sim, "verdict"), "within_guarantee": _value(sim, "within_guarantee"),
        "tracking_error_max": _value(sim, "max_tracking_error"),
        "tracking_error_rms": _value(sim, "rms_tracking_error"),
        "steady_state_error": _value(sim, "steady_state_error"),
    }


# ----------------------------------------------------------------------- on a worker


def run_variant(variant_dir: str, digest: str, attempt: int,
                before: Callable[[str, int], None] | None = None) -> dict[str, Any]:
    """Run every stage of one variant and commit its row (runs on a Dask worker).

    Args:
        variant_dir: ``DIR/variants/<id>``, holding task.toml and robot.toml.
        digest: the SHA-256 of the variant's inputs.
        attempt: 1 for the first submission, 2 for the first retry, ...
        before: called as ``before(id, attempt)`` before the stages run.

    Returns:
        The row's numbers, ``status`` (``"ok"`` or ``"failed: <message>"``), ``digest``,
        ``attempts`` and ``time_s``. Only errors that are not a RobocertError escape.
    """
    vdir = Path(variant_dir)
    if before is not None:
        before(vdir.name, attempt)
    start = time.perf_counter()
    out = vdir / "out"
    try:
        run_task(load_task(vdir / TASK_FILE), out, progress=False)
        row = variant_numbers(out)
        row["status"] = "ok"
    except (OutputError, StageFileError):
        raise  # the folder, not the design: not the variant's answer, so tried again
    except RobocertError as exc:
        row = {"status": f"failed: {exc}"}
    row.update(id=vdir.name, digest=digest, attempts=attempt,
               time_s=time.perf_counter() - start)
    with output_dir(vdir, stage="sweep") as staging:
        write_stage_json(staging / RESULT, {"format": RESULT_FORMAT, "row": row})
    return row


# --------------------------------------------------------------------- on the client


def _write_if_changed(path: Path, data: bytes) -> None:
    if path.is_file() and path.read_bytes() == data:
        return
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _write_inputs(root: Path, variant: Variant) -> Path:
    vdir = root / VARIANTS / variant.id
    vdir.mkdir(parents=True, exist_ok=True)
    _write_if_changed(vdir / TASK_FILE, variant.task_bytes)
    _write_if_changed(vdir / variant.robot_name, variant.robot_bytes)
    return vdir


def _committed_row(vdir: Path, variant: Variant, stages: tuple[str, ...]) -> dict[str, Any] | None:
    """The variant's committed row when it is complete and for these inputs, else None."""
    if not (vdir / RESULT).is_file() or not (vdir / MANIFEST).is_file():
        return None
    try:
        doc = read_stage_json(vdir / RESULT)
        row = doc.get("row")
        if doc.get("format") != RESULT_FORMAT or not isinstance(row, dict):
            return None
        robot = (vdir / variant.robot_name).read_bytes()
        if (row.get("digest") != variant.digest
                or variant_digest((vdir / TASK_FILE).read_bytes(), robot) != variant.digest):
            return None
        if row.get("status") == "ok":
            out = vdir / "out"
            for stage in stages:
                if not (out / STAGE_FILES[stage]).is_file():
                    return None
                check_stage(out, stage)
    except (StageFileError, OSError):
        return None
    return dict(row)


def _arrow_type(kind: str) -> Any:
    import pyarrow as pa

    return {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(),
            "str": pa.string()}[kind]


def _cell(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == "float":
        return float(value) if isinstance(value, int | float) else None
    if kind == "int":
        return int(value) if isinstance(value, int | float) and float(value).is_integer() else None
    if kind == "bool":
        return bool(value) if isinstance(value, bool) else None
    return str(value)


def _table(plan: SweepPlan, rows: dict[str, dict[str, Any]]) -> Any:
    """The rows as a pyarrow Table, sorted by id, with a fixed schema."""
    import pyarrow as pa

    cols = sweep_columns(plan)
    values = {v.id: v.values for v in plan.variants}
    records = []
    for vid in sorted(rows):
        merged = {**rows[vid], **values[vid], "id": vid}
        records.append({name: _cell(merged.get(name), kind) for name, kind in cols})
    schema = pa.schema([(name, _arrow_type(kind)) for name, kind in cols])
    return pa.Table.from_pylist(records, schema=schema)


def _write_table(path: Path, table: Any) -> None:
    """Write the parquet file atomically (temp file, then rename)."""
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


@contextmanager
def sweep_client(scheduler: Any = None, n_workers: int | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` (address or Client), else on a new LocalCluster.

    The LocalCluster has ``n_workers`` (default: one per core) worker processes of one
    thread each (and, by Dask's default, one BLAS/OpenMP thread), listens on 127.0.0.1
    only, has no dashboard and runs with :data:`CLUSTER_CONFIG`.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None and not isinstance(scheduler, str):
        yield scheduler  # a Client the caller owns
        return
    if isinstance(scheduler, str):
        with Client(scheduler) as client:
            yield client
        return
    n = n_workers or os.cpu_count() or 1
    with dask.config.set(CLUSTER_CONFIG), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                         dashboard_address=None,
                         scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster, \
            Client(cluster) as client:
        yield client


def _failure(exc: BaseException) -> str:
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        return "the worker process running it died"
    return f"{type(exc).__name__}: {exc}"


def run_sweep(task_path: str | Path, vary: list[str], out_dir: str | Path, *,
              zip_: bool = False, scheduler: Any = None, n_workers: int | None = None,
              retries: int = 1, seed: int = 0, overrides: list[str] | tuple[str, ...] = (),
              objective: str | None = None, report: bool = True,
              before_variant: Callable[[str, int], None] | None = None,
              on_result: Callable[[dict[str, Any]], None] | None = None) -> SweepResult:
    """Run (or resume) a sweep of ``task_path`` over ``vary`` into ``out_dir``.

    Args:
        task_path: the task file.
        vary: ``KEY=SPEC`` items (:mod:`robocert.pipeline.sweep_spec`).
        out_dir: the sweep's folder.
        zip_: zip the items (same length) instead of a grid.
        scheduler: None (a new LocalCluster), ``"tcp://HOST:PORT"`` or a Client.
        n_workers: worker processes of the LocalCluster (default: one per core).
        retries: further submissions of a variant whose worker died or that raised an
            error that is not a RobocertError.
        seed: seed of the random samples.
        overrides: ``--set section.key=value`` applied to every variant.
        objective: ``"min:COLUMN"`` or ``"max:COLUMN"`` (default: by the stages).
        report: write sweep.html and its PNGs.
        before_variant: called on the worker as ``f(id, attempt)`` before a variant runs.
        on_result: called on the client with each finished row.

    Raises:
        TaskFileError: a bad ``--vary`` item, ``--set`` or task file (before any work).
        OutputError: ``out_dir`` cannot be written.
    """
    if retries < 0:
        raise TaskFileError("--retries", "", "", f"must be >= 0, got {retries}")
    if n_workers is not None and n_workers < 1:
        raise TaskFileError("--workers", "", "", f"must be >= 1, got {n_workers}")
    plan = plan_sweep(task_path, vary, zipped=zip_, seed=seed, overrides=overrides)
    cols = [name for name, _ in sweep_columns(plan)]
    goal = parse_objective(objective, cols) if objective else default_objective(
        plan.stages, plan.robot_kind)
    check_output_dir(out_dir)
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    write_json(root / DEFINITION, plan.describe())
    rows: dict[str, dict[str, Any]] = {}
    todo: list[tuple[Variant, Path]] = []
    skipped: list[str] = []
    for variant in plan.variants:
        vdir = _write_inputs(root, variant)
        found = _committed_row(vdir, variant, plan.stages)
        if found is None:
            todo.append((variant, vdir))
        else:
            rows[variant.id] = found
            skipped.append(variant.id)
    parquet = root / TABLE
    ran: list[str] = []
    if not todo:
        _write_table(parquet, _table(plan, rows))
    else:
        from distributed import as_completed

        with sweep_client(scheduler, n_workers) as client:
            def submit(variant: Variant, vdir: Path, attempt: int) -> Any:
                fut = client.submit(run_variant, str(vdir.resolve()), variant.digest, attempt,
                                    before_variant, key=f"robocert-variant-{variant.id}-"
                                    f"{attempt}-{time.time_ns()}", pure=False)
                pending[fut.key] = (variant, vdir, attempt)
                return fut

            pending: dict[str, tuple[Variant, Path, int]] = {}
            queue = as_completed([submit(v, d, 1) for v, d in todo])
            _write_table(parquet, _table(plan, rows))  # the reused rows, while the others run
            for fut in queue:
                variant, vdir, attempt = pending.pop(fut.key)
                try:
                    row = fut.result()
                except Exception as exc:  # a dead worker or an unexpected error
                    reason = _failure(exc)
                    if attempt <= retries:
                        queue.add(submit(variant, vdir, attempt + 1))
                        continue
                    row = {"status": f"failed: {reason} (attempt {attempt} of "
                                     f"{retries + 1})", "digest": variant.digest,
                           "attempts": attempt, "time_s": None}
                fut.release()
                rows[variant.id] = row
                ran.append(variant.id)
                _write_table(parquet, _table(plan, rows))
                if on_result is not None:
                    on_result({**row, **variant.values, "id": variant.id})
    table = _table(plan, rows).to_pandas()
    records = table.to_dict("records")
    best = best_row(records, goal) if goal is not None else None
    html = write_sweep_report(root, records, plan.describe(), plan.keys, goal,
                              best) if report else None
    failed = sorted(r["id"] for r in records if str(r["status"]).startswith("failed"))
    return SweepResult(root, table, parquet, html, best, goal, sorted(ran), sorted(skipped),
                       failed)
