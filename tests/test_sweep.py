"""Design sweeps on Dask: variants, ids, worker deaths, resuming, and bad --vary items.

The sweeps use the pendulum task (PD plus computed feedforward, seed 001 section 4.6)
with ``simulate.Kp`` and ``robot.link.1.mass`` varied; each row is checked against the
same variant run in this process through robocert.stages (and the seed's printed
q~ = -67.87 at Kp = 0.1).
"""

from __future__ import annotations

import functools
import hashlib
import os
import signal
from pathlib import Path
from typing import Any

import dask
import numpy as np
import pyarrow.parquet as pq
import pytest

from robocert import stages
from robocert.errors import TaskFileError
from robocert.io import read_stage_json
from robocert.pipeline.sweep import TABLE, VARIANTS, run_sweep, sweep_client
from robocert.pipeline.sweep_spec import dump_toml, plan_sweep
from robocert.tasks import load_task

ROOT = Path(__file__).resolve().parents[1]
PENDULUM = ROOT / "examples" / "tasks" / "pendulum_pd_ff.toml"
RPDR_TASK = ROOT / "examples" / "tasks" / "rpdr_circle.toml"
#: A short simulation for the sweeps that test the machinery, not the numbers.
SHORT = ["simulate.t_end=5.0"]
TIMINGS = ["time_s", "attempts"]


@pytest.fixture(scope="module")
def client() -> Any:
    """The LocalCluster that run_sweep makes without a scheduler, with 2 worker processes,
    shared by the tests."""
    with sweep_client(None, 2) as cli:
        yield cli


def _table(folder: Path) -> Any:
    return pq.read_table(folder / TABLE).to_pandas()


def _kill_first_run(marker: str, variant_id: str, attempt: int) -> None:
    """Kill this worker process the first time any variant of the sweep starts."""
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.close(fd)
    os.kill(os.getpid(), signal.SIGKILL)


class _NoCluster:
    """A scheduler stand-in that fails the test when anything is submitted."""

    def submit(self, *args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a variant was submitted")


# ------------------------------------------------------------------------- spec parsing


def test_range_list_and_seeded_sample() -> None:
    plan = plan_sweep(PENDULUM, ["simulate.Kp=0.25:0.35:11"])
    assert [v.values["simulate.Kp"] for v in plan.variants] == pytest.approx(
        list(np.linspace(0.25, 0.35, 11)), abs=1e-12)
    assert plan.variants[5].values["simulate.Kp"] == 0.3
    a = plan_sweep(PENDULUM, ["simulate.Kp=uniform(0.25,0.35)*64"], seed=0)
    b = plan_sweep(PENDULUM, ["simulate.Kp=uniform(0.25,0.35)*64"], seed=0)
    c = plan_sweep(PENDULUM, ["simulate.Kp=uniform(0.25,0.35)*64"], seed=1)
    draws = [v.values["simulate.Kp"] for v in a.variants]
    assert len(draws) == 64 and all(0.25 <= x <= 0.35 for x in draws)
    assert [v.id for v in a.variants] == [v.id for v in b.variants]
    assert draws != [v.values["simulate.Kp"] for v in c.variants]
    # numpy's generator, independently: seed [0, item index]
    expect = np.random.default_rng([0, 0]).uniform(0.25, 0.35, 64)
    assert draws == pytest.approx(expect, abs=1e-11)


def test_grid_zip_and_variant_files() -> None:
    grid = plan_sweep(PENDULUM, ["simulate.Kp=1,2,3", "robot.link.pendulum.mass=1.0,2.0"])
    assert [tuple(v.values.values()) for v in grid.variants] == [
        (1.0, 1.0), (1.0, 2.0), (2.0, 1.0), (2.0, 2.0), (3.0, 1.0), (3.0, 2.0)]
    zipped = plan_sweep(PENDULUM, ["simulate.Kp=1,2", "robot.link.1.mass=1.5,2.5"],
                        zipped=True)
    assert [tuple(v.values.values()) for v in zipped.variants] == [(1.0, 1.5), (2.0, 2.5)]
    v = zipped.variants[1]
    assert v.id == hashlib.sha256(len(v.task_bytes).to_bytes(8, "big") + v.task_bytes
                                  + len(v.robot_bytes).to_bytes(8, "big")
                                  + v.robot_bytes).hexdigest()[:16]
    import tomllib

    task = tomllib.loads(v.task_bytes.decode())
    robot = tomllib.loads(v.robot_bytes.decode())
    assert task["robot"] == "robot.toml" and task["simulate"]["Kp"] == 2.0
    assert robot["link"][0]["mass"] == 2.5 and robot["link"][0]["com"] == [1.0, 0.0, 0.0]


def test_closed_chain_keys_and_toml_round_trip() -> None:
    plan = plan_sweep(RPDR_TASK, ["robot.chain.left.link.link3.a=0.27,0.28",
                                  "robot.chain.right.base.position.1=0.30,0.31",
                                  "robot.closure.1.point_b.1=0.3,0.31", "domain.zeta1=0.4,0.6"],
                      zipped=True)
    import tomllib

    robot = tomllib.loads(plan.variants[1].robot_bytes.decode())
    assert robot["chain"][0]["link"][1]["a"] == 0.28
    assert robot["chain"][1]["base"]["position"] == [0.31, 0.0, 0.0]
    assert robot["closure"][0]["point_b"] == [0.31, 0.0, 0.0]
    assert plan.stages == ("certify", "plan", "simulate") and plan.robot_kind == "closed_chain"
    data = tomllib.loads((ROOT / "examples" / "robots" / "rpdr.toml").read_text())
    assert tomllib.loads(dump_toml(data)) == data


@pytest.mark.parametrize(("item", "match"), [
    ("simulate.Kq=1,2", r"--vary: simulate.Kq=1,2: .*no field 'Kq' \(it has: .*Kp"),
    ("robot.link.3.mass=1", r"has 1 entries; 3 is not one of 1..1 or a name \(pendulum\)"),
    ("robot.link.arm.mass=1", r"no entry named 'arm'"),
    ("robot.link.1.com=1,2", r"is a list of 3, not a single value; address one entry"),
    ("robot.link.1.name=1", r"value 1 does not fit the field, which holds str"),
    ("plan.f_i=1,2", r"has no \[plan\] section"),
    ("Kp=1", r"unknown first part 'Kp'"),
    ("simulate.Kp", r"expected KEY=SPEC"),
    ("simulate.Kp=", r"no values after '='"),
    ("simulate.Kp=1:2", r"expected START:STOP:N"),
    ("simulate.Kp=1:2:x", r"N 'x' is not a whole number"),
    ("simulate.Kp=a:2:3", r"START 'a' is not a number"),
    ("simulate.Kp=uniform(2,1)*3", r"needs LOW < HIGH"),
    ("simulate.Kp=normal(0,1)*3", r"uniform\(LOW,HIGH\)\*N"),
    ("simulate.Kp=1,1", r"a value repeats"),
])
def test_bad_vary_is_refused_before_any_work(tmp_path: Path, item: str, match: str) -> None:
    out = tmp_path / "sweep"
    with pytest.raises(TaskFileError, match=match):
        run_sweep(PENDULUM, [item], out, scheduler=_NoCluster())
    assert not out.exists()


def test_zip_lengths_and_same_field_twice(tmp_path: Path) -> None:
    with pytest.raises(TaskFileError, match=r"--zip needs the same number of values .*"
                                            r"simulate.Kp=1,2 has 2, .* has 3"):
        run_sweep(PENDULUM, ["simulate.Kp=1,2", "simulate.Kv=1,2,3"], tmp_path / "a",
                  zip_=True, scheduler=_NoCluster())
    with pytest.raises(TaskFileError, match=r"same field as --vary robot.link.1.mass=1,2"):
        run_sweep(PENDULUM, ["robot.link.1.mass=1,2", "robot.link.pendulum.mass=3,4"],
                  tmp_path / "b", scheduler=_NoCluster())
    with pytest.raises(TaskFileError, match=r"two variants have the same values "
                                            r"\(simulate.Kp=2.0, simulate.Kv=1.0\)"):
        run_sweep(PENDULUM, ["simulate.Kp=2,2", "simulate.Kv=1,1"], tmp_path / "c",
                  zip_=True, scheduler=_NoCluster())
    assert not any((tmp_path / x).exists() for x in "abc")


# ---------------------------------------------------------------------------- on Dask


def _direct(tmp_path: Path, kp: float, mass: float) -> dict[str, Any]:
    """The same variant run in this process: robot file edited by hand, --set Kp."""
    robot = (ROOT / "examples" / "robots" / "pendulum.toml").read_text()
    assert "mass = 1.0 " in robot
    folder = tmp_path / f"direct_{kp}_{mass}"
    folder.mkdir()
    (folder / "pendulum.toml").write_text(robot.replace("mass = 1.0 ", f"mass = {mass} "))
    task_text = PENDULUM.read_text().replace('"../robots/pendulum.toml"', '"pendulum.toml"')
    (folder / "task.toml").write_text(task_text)
    task = load_task(folder / "task.toml", [f"simulate.Kp={kp}"])
    stages.simulate(task, folder / "out")
    return dict(read_stage_json(folder / "out" / "simulation.json"))


def _page_faults_of_temporaries() -> int:
    """Minor page faults of 100 numpy temporaries of 1.6 MB (390 pages each) made and freed."""
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    total = 0.0
    for _ in range(100):
        total += float(np.ones(200_000).sum())
    assert total == 100 * 200_000
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


def test_the_local_cluster(client: Any) -> None:
    info = client.scheduler_info()
    workers = info["workers"].values()
    assert info["address"].startswith("tcp://127.0.0.1:") and len(workers) == 2
    assert all(w["nthreads"] == 1 for w in workers)
    pids = client.run(os.getpid)
    assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
    assert not any(client.run(dask.config.get, "distributed.worker.profile.enabled").values())
    # glibc's allocator as in one process: freed temporaries are reused, not mapped again
    # (MALLOC_TRIM_THRESHOLD_ set, each would be: >= 100 * 390 faults)
    client.run(_page_faults_of_temporaries)  # the allocator settles on the first pass
    assert all(n < 100 * 390 // 4 for n in client.run(_page_faults_of_temporaries).values())


def test_sweep_on_a_local_cluster(tmp_path: Path, client: Any) -> None:
    out = tmp_path / "sweep"
    result = run_sweep(PENDULUM, ["simulate.Kp=0.1,10,10", "robot.link.1.mass=1,1,2"], out,
                       zip_=True, scheduler=client)
    table = _table(out)
    assert len(table) == 3 and table["id"].is_unique and list(table["id"]) == sorted(table["id"])
    assert set(table["status"]) == {"ok"} and result.ran == sorted(table["id"])
    low = table[(table["simulate.Kp"] == 0.1) & (table["robot.link.1.mass"] == 1.0)].iloc[0]
    assert low["steady_state_error"] == pytest.approx(67.87, abs=0.005)  # seed 001, Fig. 3
    assert low["verdict"] == "fail"
    direct = _direct(tmp_path, 10.0, 2.0)
    row = table[(table["simulate.Kp"] == 10.0) & (table["robot.link.1.mass"] == 2.0)].iloc[0]
    assert row["verdict"] == direct["verdict"]
    assert row["tracking_error_max"] == pytest.approx(direct["max_tracking_error"], rel=1e-9)
    assert row["tracking_error_rms"] == pytest.approx(direct["rms_tracking_error"], rel=1e-9)
    assert row["steady_state_error"] == pytest.approx(direct["steady_state_error"], abs=1e-9)
    for vid, digest in zip(table["id"], table["digest"], strict=True):
        vdir = out / VARIANTS / vid
        task, robot = (vdir / "task.toml").read_bytes(), (vdir / "robot.toml").read_bytes()
        h = hashlib.sha256(len(task).to_bytes(8, "big") + task + len(robot).to_bytes(8, "big")
                           + robot).hexdigest()
        assert digest == h and vid == h[:16]
        assert (vdir / "out" / "report.md").is_file()
    best = table.loc[table["tracking_error_rms"].idxmin()]
    assert best["simulate.Kp"] == 10.0 and best["verdict"] == "pass"
    assert result.best is not None and result.best["id"] == best["id"]
    page = (out / "sweep.html").read_text()
    assert f'href="variants/{best["id"]}/out/report.md"' in page
    assert "data:image/png;base64," in page and (out / "sweep_tracking_error_max.png").is_file()


def test_worker_killed_mid_sweep(tmp_path: Path, client: Any) -> None:
    out = tmp_path / "sweep"
    kill = functools.partial(_kill_first_run, str(tmp_path / "killed"))
    result = run_sweep(PENDULUM, ["simulate.Kp=1,5,10"], out, scheduler=client,
                       overrides=SHORT, before_variant=kill)
    assert (tmp_path / "killed").is_file()
    table = _table(out)
    assert len(table) == 3 and table["id"].is_unique
    assert sorted(table["simulate.Kp"]) == [1.0, 5.0, 10.0]
    assert set(table["status"]) == {"ok"} and not result.failed
    assert table["attempts"].max() == 2  # the killed variant ran again, once
    again = tmp_path / "again"
    run_sweep(PENDULUM, ["simulate.Kp=1,5,10"], again, scheduler=client, overrides=SHORT)
    assert _table(again).drop(columns=TIMINGS).equals(table.drop(columns=TIMINGS))


def test_a_dead_worker_without_retries_is_recorded(tmp_path: Path, client: Any) -> None:
    out = tmp_path / "sweep"
    kill = functools.partial(_kill_first_run, str(tmp_path / "killed"))
    result = run_sweep(PENDULUM, ["simulate.Kp=2,3"], out, scheduler=client, overrides=SHORT,
                       retries=0, before_variant=kill)
    table = _table(out)
    assert len(table) == 2 and table["id"].is_unique
    dead = table[table["status"] != "ok"]
    assert len(dead) >= 1 and result.failed == sorted(dead["id"])
    assert all(s == "failed: the worker process running it died (attempt 1 of 1)"
               for s in dead["status"])
    # not committed: the next run tries them again, and only them
    again = run_sweep(PENDULUM, ["simulate.Kp=2,3"], out, scheduler=client, overrides=SHORT)
    assert again.ran == sorted(dead["id"]) and not again.failed


def test_resume_runs_only_the_missing_variant(tmp_path: Path, client: Any) -> None:
    out = tmp_path / "sweep"
    vary = ["simulate.Kp=1,5,10"]
    first = run_sweep(PENDULUM, vary, out, scheduler=client, overrides=SHORT)
    before = _table(out)
    gone = before["id"].iloc[1]
    import shutil

    shutil.rmtree(out / VARIANTS / gone / "out")
    seen: list[str] = []
    second = run_sweep(PENDULUM, vary, out, scheduler=client, overrides=SHORT,
                       on_result=lambda row: seen.append(row["id"]))
    assert seen == [gone] and second.ran == [gone]
    assert second.skipped == sorted(set(first.ran) - {gone})
    after = _table(out)
    assert after.drop(columns=TIMINGS).equals(before.drop(columns=TIMINGS))
    third = run_sweep(PENDULUM, vary, out, scheduler=_NoCluster(), overrides=SHORT)
    assert third.ran == [] and len(third.skipped) == 3
