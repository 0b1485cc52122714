"""Benchmark: a design sweep of RPDR domain certificates on a LocalCluster against one process.

The sweep varies ``domain.zeta1`` of the circle task's ``[domain]`` section
(examples/tasks/rpdr_circle.toml: the box D' of section 5.7, e = 5e-4 rad,
qdot_max = 6 rad/s, the interval proofs of c1 and the b_ij on, 8 IPOPT starts,
a 41-point covering) over N values in [0.3, 0.7] (default N = 32). The same
variants run

* in this process, one after the other (:func:`robocert.pipeline.sweep.run_variant`);
* split over as many plain processes as cores, side by side (no Dask; each process
  alternately takes the next variant, timed from a barrier once all have started): the
  most a run of that many processes can gain on this machine (memory, caches and clock
  shared by the cores);
* on a :class:`distributed.LocalCluster` with one single-threaded worker process
  per core (:func:`robocert.pipeline.sweep.run_sweep`), its start-up timed apart;

and the ratios of the wall times are printed, with the scheduler's overhead per
task: the round trip of a trivial task (submit, run, result) one at a time, and the
time per task of a batch of trivial tasks.

Where the time goes: the wall time of one certificate (median) in this process and
inside a worker (the row's ``time_s``), the CPU time per certificate in this process
and in the worker processes, and the CPU time of this process (client, scheduler and
nannies) during the cluster run; and, for each phase, the CPU time other work took
meanwhile (the machine's busy time less this benchmark's, and the time the host of a
virtual machine took from its cores), since a machine shared with other work slows the
phases unevenly: under Linux's autogroup scheduling one busy session elsewhere leaves
this one a single core's share however many processes it runs, so the one-process run
loses little and the parallel runs up to half. ``--dask-defaults`` runs the cluster
with Dask's default worker settings instead of
:data:`robocert.pipeline.sweep.CLUSTER_CONFIG` (only the two settings the sweep needs
for its guarantees kept), for comparison.

Machines that share cores with other work also vary from one minute to the next (the
same certificate took 2.7 s to 4.1 s in quiet runs of a 2-core virtual machine);
``--repeat R`` runs the three R times in turn and prints the medians of the ratios.

Run from the repository root:
``python benchmarks/sweep.py [N] [--cheap] [--dask-defaults] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import psutil

if __name__ == "__main__":  # run as a script: import the packages of the repository root
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from robocert.pipeline.sweep import (  # noqa: E402
    CLUSTER_CONFIG,
    VARIANTS,
    run_sweep,
    run_variant,
    sweep_client,
)
from robocert.pipeline.sweep_spec import plan_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "examples" / "robots" / "rpdr.toml"
#: The [domain] section of examples/tasks/rpdr_circle.toml.
DOMAIN = """
[domain]
lower = [-30.0, 150.0, 95.0, -151.0]
upper = [30.0, 210.0, 151.0, -95.0]
zeta1 = 0.5
e = 0.0005
qdot_max = 6.0
"""
CHEAP = ["domain.prove=false", "domain.starts=2", "domain.grid=21"]


def _write_variant(folder: Path, variant: Any) -> str:
    vdir = folder / VARIANTS / variant.id
    vdir.mkdir(parents=True)
    (vdir / "task.toml").write_bytes(variant.task_bytes)
    (vdir / variant.robot_name).write_bytes(variant.robot_bytes)
    return str(vdir)


def _run_half(items: list[tuple[str, str]], barrier: Any, times: Any) -> None:
    """Run the variants one after the other once both processes are ready; put the wall time."""
    barrier.wait()
    t0 = time.perf_counter()
    for vdir, digest in items:
        run_variant(vdir, digest, 1)
    times.put(time.perf_counter() - t0)


def _pair(items: list[tuple[str, str]], workers: int) -> float:
    """Wall time of the variants split over ``workers`` plain processes (no Dask), s: the
    most a scheme of that many processes can gain on this machine."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    barrier, times = ctx.Barrier(workers), ctx.Queue()
    procs = [ctx.Process(target=_run_half, args=(items[k::workers], barrier, times))
             for k in range(workers)]
    for proc in procs:
        proc.start()
    walls = [times.get() for _ in procs]
    for proc in procs:
        proc.join()
        if proc.exitcode != 0:
            raise SystemExit(f"a side-by-side process failed (exit {proc.exitcode})")
    return max(walls)


def _trivial() -> None:
    return None


def _overhead(client, n: int = 100) -> tuple[float, float]:
    """(round trip of one trivial task at a time, time per task of a batch of n), s."""
    trips = []
    for i in range(n):
        t0 = time.perf_counter()
        client.submit(_trivial, key=f"trip-{i}", pure=False).result()
        trips.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    client.gather([client.submit(_trivial, key=f"batch-{i}", pure=False) for i in range(n)])
    return statistics.median(trips), (time.perf_counter() - t0) / n


def _cpu(processes: list[Any]) -> float:
    """User + system CPU time of the processes still running, s."""
    total = 0.0
    for proc in processes:
        with contextlib.suppress(psutil.Error):
            times = proc.cpu_times()
            total += times.user + times.system
    return total


def _own_cpu() -> float:
    """CPU time of this process, its waited-for children and its live descendants, s."""
    total = sum(getattr(resource.getrusage(who), f) for who in
                (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN) for f in ("ru_utime", "ru_stime"))
    for proc in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            times = proc.cpu_times()
            total += times.user + times.system
    return total


def _machine_cpu() -> tuple[float, float]:
    """(CPU time all cores have spent busy since boot, time the host took from them), s."""
    t = psutil.cpu_times()
    busy = t.user + t.nice + t.system + getattr(t, "irq", 0.0) + getattr(t, "softirq", 0.0)
    return busy, getattr(t, "steal", 0.0)


@dataclass
class _Phase:
    """Wall time of a phase and the CPU time other work took meanwhile, s."""

    wall: float = 0.0
    other_cpu: float = 0.0  # other processes of this machine
    steal: float = 0.0  # taken from this machine's cores by the host of the virtual machine

    @contextlib.contextmanager
    def measure(self) -> Iterator[None]:
        t0, (b0, s0), o0 = time.perf_counter(), _machine_cpu(), _own_cpu()
        yield
        self.wall = time.perf_counter() - t0
        (b1, s1), o1 = _machine_cpu(), _own_cpu()
        self.other_cpu, self.steal = max(0.0, (b1 - b0) - (o1 - o0)), s1 - s0

    @property
    def note(self) -> str:
        return (f"other work meanwhile: {self.other_cpu:.1f} CPU-s on this machine, "
                f"{self.steal:.1f} s taken by the host")


@contextlib.contextmanager
def _cluster(workers: int, dask_defaults: bool) -> Iterator[Any]:
    """The LocalCluster run_sweep makes, or one with Dask's default worker settings."""
    if not dask_defaults:
        with sweep_client(None, workers) as client:
            yield client
        return
    import dask
    from distributed import Client, LocalCluster

    needed = {k: CLUSTER_CONFIG[k] for k in ("distributed.scheduler.allowed-failures",
                                             "distributed.worker.daemon")}
    with dask.config.set(needed), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                         host="127.0.0.1", dashboard_address=None,
                         scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster, \
            Client(cluster) as client:
        yield client


@dataclass
class _Round:
    """One round: the same variants in one process, side by side and on the cluster."""

    one: _Phase
    pair: _Phase
    start: _Phase
    dask: _Phase

    @property
    def ratio(self) -> float:
        return self.one.wall / self.dask.wall

    @property
    def ratio_with_start(self) -> float:
        return self.one.wall / (self.dask.wall + self.start.wall)

    @property
    def ceiling(self) -> float:
        return self.one.wall / self.pair.wall


def _round(plan: Any, task: Path, vary: list[str], overrides: list[str], folder: Path,
           workers: int, dask_defaults: bool, last: bool) -> _Round:
    """Run and print one round; with ``last``, also the scheduler's overhead per task."""
    n = len(plan.variants)
    rnd = _Round(_Phase(), _Phase(), _Phase(), _Phase())
    walls = []
    c0 = time.process_time()
    with rnd.one.measure():
        for variant in plan.variants:
            row = run_variant(_write_variant(folder / "one", variant), variant.digest, 1)
            if row["status"] != "ok":
                raise SystemExit(f"variant {variant.id}: {row['status']}")
            walls.append(row["time_s"])
    cpu_one = time.process_time() - c0
    items = [(_write_variant(folder / "pair", v), v.digest) for v in plan.variants]
    with rnd.pair.measure():
        _pair(items, workers)

    environ = dict(os.environ)  # the nannies write their settings into it
    with contextlib.ExitStack() as stack:
        stack.callback(lambda: (os.environ.clear(), os.environ.update(environ)))
        with rnd.start.measure():
            client = stack.enter_context(_cluster(workers, dask_defaults))
            client.wait_for_workers(workers)
        me = psutil.Process()
        children = me.children(recursive=True)  # the worker processes
        c0, cw0 = _cpu([me]), _cpu(children)
        finished: list[tuple[float, float]] = []  # (when, the row's time_s)
        with rnd.dask.measure():
            t0 = time.perf_counter()
            result = run_sweep(task, vary, folder / "dask", scheduler=client,
                               overrides=overrides, report=False,
                               on_result=lambda row: finished.append(
                                   (time.perf_counter() - t0, row["time_s"])))
        cpu_client, cpu_workers = _cpu([me]) - c0, _cpu(children) - cw0
        trip, batch = _overhead(client) if last else (None, None)
    if result.failed:
        raise SystemExit(f"failed variants: {result.failed}")
    t_one, t_dask = rnd.one.wall, rnd.dask.wall
    print(f"one process:   {t_one:9.2f} s  ({t_one / n:.2f} s per certificate; median "
          f"{statistics.median(walls):.2f} s, {min(walls):.2f} to {max(walls):.2f} s; "
          f"CPU {cpu_one / n:.2f} s per certificate; {rnd.one.note})")
    print("  per certificate in plan order (zeta1 rising), s: "
          + " ".join(f"{w:.2f}" for w in walls))
    print(f"{workers} plain processes side by side (no Dask): {rnd.pair.wall:.2f} s (ratio "
          f"{rnd.ceiling:.2f}: the most {workers} processes gain on this machine; "
          f"{rnd.pair.note})")
    print(f"LocalCluster:  {t_dask:9.2f} s  (+ {rnd.start.wall:.2f} s to start the cluster; "
          f"median {statistics.median(result.table['time_s']):.2f} s per certificate in a "
          f"worker; CPU {cpu_workers / n:.2f} s per certificate in the workers, "
          f"{cpu_client:.2f} s in the client, scheduler and nannies; {rnd.dask.note})")
    busy = float(result.table["time_s"].sum())
    first = min(when - took for when, took in finished)
    ends = sorted(when for when, _ in finished)
    print(f"workers idle: {workers * t_dask - busy:.2f} s of {workers} x {t_dask:.2f} s; the "
          f"first variant started {first:.2f} s after run_sweep was called, the last ended "
          f"{ends[-1] - ends[-2] if n > 1 else 0.0:.2f} s after the one before it and "
          f"run_sweep returned {t_dask - ends[-1]:.2f} s later")
    print(f"ratio one process / cluster: {rnd.ratio:.2f} "
          f"(with start-up: {rnd.ratio_with_start:.2f})")
    if trip is not None:
        print(f"scheduler overhead per task: {trip * 1e3:.2f} ms round trip (one at a time), "
              f"{batch * 1e3:.2f} ms per task in a batch of 100")
    return rnd


def main(n: int = 32, cheap: bool = False, dask_defaults: bool = False,
         repeat: int = 1) -> None:
    workers = os.cpu_count() or 1
    vary = [f"domain.zeta1=0.3:0.7:{n}"]
    overrides = CHEAP if cheap else []
    setting = "cheap (prove = false, 2 starts, 21-point covering)" if cheap else \
        "as rpdr_circle.toml (proofs on, 8 starts, 41-point covering)"
    cluster = "Dask's default worker settings" if dask_defaults else "CLUSTER_CONFIG"
    print(f"{n} RPDR domain certificates, settings {setting}, {workers} workers ({cluster})")
    rounds = []
    with tempfile.TemporaryDirectory(prefix="robocert-sweep-bench-") as tmp:
        task = Path(tmp) / "rpdr_domain.toml"
        task.write_text(f'robot = "{ROBOT}"\n{DOMAIN}')
        plan = plan_sweep(task, vary, overrides=overrides)
        for k in range(repeat):
            if repeat > 1:
                print(f"round {k + 1} of {repeat}")
            rounds.append(_round(plan, task, vary, overrides, Path(tmp) / f"round{k}", workers,
                                 dask_defaults, last=k == repeat - 1))
    if repeat > 1:
        med = statistics.median
        print(f"median of {repeat} rounds: ratio one process / cluster "
              f"{med(r.ratio for r in rounds):.2f} (with start-up: "
              f"{med(r.ratio_with_start for r in rounds):.2f}); side by side "
              f"{med(r.ceiling for r in rounds):.2f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", nargs="?", type=int, default=32, help="variants (default 32)")
    parser.add_argument("--cheap", action="store_true", help="certificates without proofs")
    parser.add_argument("--dask-defaults", action="store_true",
                        help="the cluster with Dask's default worker settings")
    parser.add_argument("--repeat", type=int, default=1,
                        help="rounds (one process, side by side, cluster), each printed, "
                             "and their medians")
    args = parser.parse_args()
    main(args.n, args.cheap, args.dask_defaults, args.repeat)
