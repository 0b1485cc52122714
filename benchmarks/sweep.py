"""Benchmark: a design sweep of RPDR domain certificates on a LocalCluster against one process.

The sweep varies ``domain.zeta1`` of the circle task's ``[domain]`` section
(examples/tasks/rpdr_circle.toml: the box D' of section 5.7, e = 5e-4 rad,
qdot_max = 6 rad/s, the interval proofs of c1 and the b_ij on, 8 IPOPT starts,
a 41-point covering) over N values in [0.3, 0.7] (default N = 32). The same
variants run

* in this process, one after the other (:func:`robocert.pipeline.sweep.run_variant`);
* on a :class:`distributed.LocalCluster` with one single-threaded worker process
  per core (:func:`robocert.pipeline.sweep.run_sweep`), its start-up timed apart;

and the ratio of the two wall times is printed, with the scheduler's overhead per
task: the round trip of a trivial task (submit, run, result) one at a time, and the
time per task of a batch of trivial tasks.

``--cheap`` certifies without the interval proofs (``prove = false``, 2 starts, a
21-point covering), which is much faster and shows the scheduling overhead more.

Run from the repository root: ``python benchmarks/sweep.py [N] [--cheap]``.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

if __name__ == "__main__":  # run as a script: import the packages of the repository root
    sys.path[0] = str(Path(__file__).resolve().parents[1])

from robocert.pipeline.sweep import VARIANTS, run_sweep, run_variant, sweep_client  # noqa: E402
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


def main(n: int = 32, cheap: bool = False) -> None:
    workers = os.cpu_count() or 1
    vary = [f"domain.zeta1=0.3:0.7:{n}"]
    overrides = CHEAP if cheap else []
    with tempfile.TemporaryDirectory(prefix="robocert-sweep-bench-") as tmp:
        task = Path(tmp) / "rpdr_domain.toml"
        task.write_text(f'robot = "{ROBOT}"\n{DOMAIN}')
        plan = plan_sweep(task, vary, overrides=overrides)
        one = Path(tmp) / "one"
        t0 = time.perf_counter()
        for variant in plan.variants:
            vdir = one / VARIANTS / variant.id
            vdir.mkdir(parents=True)
            (vdir / "task.toml").write_bytes(variant.task_bytes)
            (vdir / variant.robot_name).write_bytes(variant.robot_bytes)
            row = run_variant(str(vdir), variant.digest, 1)
            if row["status"] != "ok":
                raise SystemExit(f"variant {variant.id}: {row['status']}")
        t_one = time.perf_counter() - t0

        t0 = time.perf_counter()
        with sweep_client(None, workers) as client:  # the cluster run_sweep makes
            client.wait_for_workers(workers)
            t_start = time.perf_counter() - t0
            t0 = time.perf_counter()
            result = run_sweep(task, vary, Path(tmp) / "dask", scheduler=client,
                               overrides=overrides, report=False)
            t_dask = time.perf_counter() - t0
            trip, batch = _overhead(client)
        if result.failed:
            raise SystemExit(f"failed variants: {result.failed}")
    setting = "cheap (prove = false, 2 starts, 21-point covering)" if cheap else \
        "as rpdr_circle.toml (proofs on, 8 starts, 41-point covering)"
    print(f"{n} RPDR domain certificates, settings {setting}, {workers} workers")
    print(f"one process:   {t_one:9.2f} s  ({t_one / n:.2f} s per certificate)")
    print(f"LocalCluster:  {t_dask:9.2f} s  (+ {t_start:.2f} s to start the cluster)")
    print(f"ratio one process / cluster: {t_one / t_dask:.2f} "
          f"(with start-up: {t_one / (t_dask + t_start):.2f})")
    print(f"scheduler overhead per task: {trip * 1e3:.2f} ms round trip (one at a time), "
          f"{batch * 1e3:.2f} ms per task in a batch of 100")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--cheap"]
    main(int(args[0]) if args else 32, "--cheap" in sys.argv[1:])
