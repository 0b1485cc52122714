"""The compiled-code cache: every artefact is checked against its record before it is
loaded or run, rebuilt when it does not match, built atomically (also by concurrent
processes), and the CasADi virtual machine takes over with one warning line when the
cache cannot hold a valid artefact. Numbers are always compared with the CasADi VM
evaluation of the same Function."""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

from robocert.dynamics import realtime
from robocert.dynamics.backend import (
    ArtefactUnavailable,
    cached_artefact,
    compiler_available,
    record_path,
    verify_artefact,
)
from robocert.dynamics.fastcall import python_headers

needs_cc = pytest.mark.skipif(compiler_available() is None, reason="needs a C compiler")

# Small Functions, defined once for this process and for the child processes.
FUNCTIONS = '''
import casadi as ca


def make(kind):
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y", 2, 2)
    if kind == "probe":
        return ca.Function("probe", [x, y], [
            ca.vertcat(ca.sin(x[0]) * x[1] + ca.exp(x[2]), x[0] * x[1] * x[2]),
            y @ y + ca.cos(x[1])])
    if kind == "foreign":  # same name and signature as "probe", other numbers
        return ca.Function("probe", [x, y], [ca.vertcat(x[0] + 1, x[1]), -y])
    if kind == "other":
        return ca.Function("other", [x, y], [ca.vertcat(ca.tanh(x[0]), x[2] ** 2), 3 * y.T])
    raise ValueError(kind)


X = [0.3, -1.2, 0.7]
Y = [[1.5, -0.25], [0.5, 2.0]]
'''
_NS: dict[str, Any] = {}
exec(FUNCTIONS, _NS)
make = _NS["make"]
X, Y = np.array(_NS["X"]), np.array(_NS["Y"])

# Child: evaluates the named Functions through FastFunction (single call and C batch) and
# records the SHA-256 of every file at the moment casadi.external loads it or it is imported
# as an extension module.
CHILD = FUNCTIONS + '''
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import casadi
import numpy as np

import robocert.dynamics.fastcall as fastcall
from robocert.dynamics.backend import FastFunction

loads = []
_external = casadi.external


def external(name, path, *rest):
    loads.append([path, hashlib.sha256(Path(path).read_bytes()).hexdigest()])
    return _external(name, path, *rest)


casadi.external = external
_load_extension = fastcall.load_extension


def load_extension(path, module):
    loads.append([str(path), hashlib.sha256(Path(path).read_bytes()).hexdigest()])
    return _load_extension(path, module)


fastcall.load_extension = load_extension
go = os.environ.get("CACHE_TEST_GO")
if go:  # start together with the other children
    Path(f"{go}.ready.{os.getpid()}").touch()
    while not Path(go).exists():
        time.sleep(0.001)
x, y = np.array(X), np.array(Y)
results = {}
for kind in sys.argv[1:]:
    ff = FastFunction(make(kind))
    v, m = ff(x, y)
    bv, bm = ff.batch(np.stack([x, 2 * x]), np.stack([y, -y]))
    results[kind] = {"compiled": ff.is_compiled, "extension": ff.is_extension,
                     "v": v.tolist(), "m": m.tolist(),
                     "bv": bv.tolist(), "bm": bm.tolist()}
print(json.dumps({"results": results, "loads": loads}))
'''


def _env(cache: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("ROBOCERT_NO_CC", "CC")}
    env["ROBOCERT_CACHE"] = str(cache)
    env.update(extra)
    return env


def _finish(proc: subprocess.CompletedProcess[str] | subprocess.Popen[str], stdout: str,
            stderr: str) -> tuple[dict[str, Any], list[str]]:
    # A negative return code means the child was killed by a signal (e.g. SIGSEGV = -11).
    assert proc.returncode == 0, f"child exited with {proc.returncode}: {stderr[-3000:]}"
    warnings = [line for line in stderr.splitlines() if line.startswith("robocert:")]
    return json.loads(stdout), warnings


def run_child(cache: Path, *kinds: str, **extra: str) -> tuple[dict[str, Any], list[str]]:
    """Evaluate ``kinds`` in a fresh process using ``cache``; (output, warning lines)."""
    proc = subprocess.run([sys.executable, "-c", CHILD, *kinds], env=_env(cache, **extra),
                          capture_output=True, text=True, timeout=300, check=False)
    return _finish(proc, proc.stdout, proc.stderr)


def check_numbers(out: dict[str, Any], kind: str, compiled: bool) -> None:
    """The child's numbers equal the CasADi VM evaluation of the same Function."""
    res = out["results"][kind]
    assert res["compiled"] is compiled
    # Compiled with Python.h at hand: the library is also the extension that calls it.
    assert res["extension"] is (compiled and python_headers() is not None)
    f = make(kind)
    v, m = (np.asarray(a) for a in f(X, Y))
    np.testing.assert_allclose(np.asarray(res["v"]), v.ravel(), rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(np.asarray(res["m"]), m, rtol=1e-13, atol=1e-14)
    for k, (xk, yk) in enumerate([(X, Y), (2 * X, -Y)]):
        vk, mk = (np.asarray(a) for a in f(xk, yk))
        np.testing.assert_allclose(np.asarray(res["bv"][k]), vk.ravel(), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(np.asarray(res["bm"][k]), mk, rtol=1e-13, atol=1e-14)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one(cache: Path, pattern: str) -> Path:
    found = sorted(cache.glob(pattern))
    assert len(found) == 1, found
    return found[0]


def assert_loaded_as_recorded(out: dict[str, Any], cache: Path) -> None:
    """Every file the child loaded had, at that moment, the digest its record names."""
    assert out["loads"]
    for path, digest in out["loads"]:
        record = json.loads(record_path(Path(path)).read_text())
        assert Path(path).parent == cache and digest == record["sha256"] == _sha(Path(path))


def assert_no_leftovers(cache: Path) -> None:
    assert not [p for p in cache.iterdir() if p.name.startswith(".build-")]


# ------------------------------------------------------------ the generic helper
def _writer(payload: bytes, fail: bool = False) -> Any:
    """A build step without a C compiler: a Python command writing ``payload``."""
    def build(folder: Path) -> list[str]:
        (folder / "payload.bin").write_bytes(payload)
        code = ("import shutil, sys; sys.exit(3)" if fail else
                "import shutil, sys; shutil.copy('payload.bin', sys.argv[1])")
        return [sys.executable, "-c", code, "art.so"]
    return build


def test_record_and_reasons(tmp_path: Path) -> None:
    art = tmp_path / "cache" / "art.so"
    assert verify_artefact(art, "s1") == "missing"
    assert cached_artefact(art, "s1", _writer(b"abc" * 100)) == art
    record = json.loads(record_path(art).read_text())
    assert record["sha256"] == hashlib.sha256(b"abc" * 100).hexdigest() and record["size"] == 300
    assert record["source_sha256"] == "s1" and record["command"][0] == sys.executable
    assert verify_artefact(art, "s1") is None
    assert verify_artefact(art, "s2") == "built from another source"
    art.write_bytes(b"abc" * 99)
    assert verify_artefact(art, "s1") == "size 297 bytes, record says 300"
    art.write_bytes(b"abd" * 100)
    assert verify_artefact(art, "s1") == "content digest differs from the record"
    record_path(art).write_text("{not json")
    assert verify_artefact(art, "s1").startswith("unreadable record")
    record_path(art).unlink()
    assert verify_artefact(art, "s1") == "no record"
    assert cached_artefact(art, "s1", _writer(b"xyz")) == art     # rebuilt
    assert art.read_bytes() == b"xyz" and verify_artefact(art, "s1") is None
    assert_no_leftovers(art.parent)


def test_helper_failures(tmp_path: Path) -> None:
    with pytest.raises(ArtefactUnavailable, match=r"building art.so failed") as info:
        cached_artefact(tmp_path / "c" / "art.so", "s", _writer(b"", fail=True))
    assert info.value.reason == "compile" and not (tmp_path / "c" / "art.so").exists()
    (tmp_path / "file").write_text("")
    for folder in (tmp_path / "file", tmp_path / "file" / "sub"):
        with pytest.raises(ArtefactUnavailable, match=r"compiled-code cache .* is not usable"
                           ) as info:
            cached_artefact(folder / "art.so", "s", _writer(b"abc"))
        assert info.value.reason == "cache" and info.value.detail == str(folder)


# --------------------------------------------------------------- compiled functions
@needs_cc
def test_fresh_build(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    out, warnings = run_child(cache, "probe")
    check_numbers(out, "probe", compiled=True)
    assert warnings == []
    lib = _one(cache, "probe_*.so")
    record = json.loads(record_path(lib).read_text())
    assert record["artefact"] == lib.name and record["size"] == lib.stat().st_size
    assert record["sha256"] == _sha(lib) and lib.name[6:-3] == record["source_sha256"][:20]
    assert record["command"][0] == compiler_available() and record["compiler_version"]
    assert_loaded_as_recorded(out, cache)
    assert_no_leftovers(cache)
    again, warnings = run_child(cache, "probe")   # valid: loaded, not rebuilt
    check_numbers(again, "probe", compiled=True)
    assert warnings == [] and json.loads(record_path(lib).read_text()) == record


def _flip(data: bytes) -> bytes:
    """Every byte of the middle half inverted (code and data of the library)."""
    lo, hi = len(data) // 4, 3 * len(data) // 4
    return data[:lo] + bytes(b ^ 0xFF for b in data[lo:hi]) + data[hi:]


@needs_cc
@pytest.mark.parametrize("damage", ["truncated", "empty", "flipped", "foreign",
                                    "foreign_with_record", "no_record", "bad_record"])
def test_damaged_artefact_is_rebuilt(tmp_path: Path, damage: str) -> None:
    cache = tmp_path / "cache"
    run_child(cache, "probe")
    lib = _one(cache, "probe_*.so")
    data = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        lib.write_bytes(b"")
    elif damage == "flipped":
        lib.write_bytes(_flip(data))
    elif damage.startswith("foreign"):
        other = tmp_path / "other"
        run_child(other, "foreign")
        foreign = _one(other, "probe_*.so")
        assert foreign.name != lib.name
        shutil.copyfile(foreign, lib)
        if damage == "foreign_with_record":
            shutil.copyfile(record_path(foreign), record_path(lib))
    elif damage == "no_record":
        record_path(lib).unlink()
    else:
        record_path(lib).write_text('{"format": 1, "artefact"')
    damaged = _sha(lib)
    out, warnings = run_child(cache, "probe")
    check_numbers(out, "probe", compiled=True)
    assert warnings == []
    assert_loaded_as_recorded(out, cache)
    if damage not in ("no_record", "bad_record"):   # damaged bytes never reach the loader
        assert _sha(lib) != damaged and all(digest != damaged for _, digest in out["loads"])
    assert verify_artefact(lib, json.loads(record_path(lib).read_text())["source_sha256"]) is None
    assert_no_leftovers(cache)


@needs_cc
def test_concurrent_builders(tmp_path: Path) -> None:
    """Two processes compile the same Function into the same empty cache at once."""
    cache, go = tmp_path / "cache", tmp_path / "go"
    env = _env(cache, CACHE_TEST_GO=str(go))
    procs = [subprocess.Popen([sys.executable, "-c", CHILD, "probe", "other"], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("go.ready.*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    go.touch()
    outs = []
    for proc in procs:
        stdout, stderr = proc.communicate(timeout=300)
        outs.append(_finish(proc, stdout, stderr))
    for out, warnings in outs:
        assert warnings == []
        check_numbers(out, "probe", compiled=True)
        check_numbers(out, "other", compiled=True)
        assert_loaded_as_recorded(out, cache)
    for pattern in ("probe_*.so", "other_*.so"):
        lib = _one(cache, pattern)
        _one(cache, pattern + ".json")
        assert verify_artefact(lib, json.loads(record_path(lib).read_text())["source_sha256"]
                               ) is None
    assert_no_leftovers(cache)


# ------------------------------------------------------------------------ fallbacks
def _writable(folder: Path) -> bool:
    probe = folder / ".probe"
    try:
        probe.write_text("")
    except OSError:
        return False
    probe.unlink()
    return True


@contextlib.contextmanager
def unwritable(folder: Path) -> Iterator[None]:
    """``folder`` made unwritable (mode 555; as root, which ignores modes: ``chattr +i``).

    Skips the test when neither works; the folder is writable again afterwards.
    """
    chattr = shutil.which("chattr")
    folder.chmod(0o555)
    immutable = False
    try:
        if _writable(folder) and chattr is not None:
            immutable = subprocess.run([chattr, "+i", str(folder)], capture_output=True,
                                       check=False).returncode == 0
        if _writable(folder):
            pytest.skip("cannot make a folder unwritable here")
        yield
    finally:
        if immutable:
            subprocess.run([chattr, "-i", str(folder)], capture_output=True, check=False)
        folder.chmod(0o755)


def assert_vm_fallback(out: dict[str, Any], warnings: list[str], *kinds: str) -> None:
    for kind in kinds:
        check_numbers(out, kind, compiled=False)
    assert out["loads"] == []
    assert len(warnings) == 1 and warnings[0].endswith(
        "evaluating with the CasADi virtual machine"), warnings


@needs_cc
def test_read_only_cache(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    run_child(cache, "probe")
    lib = _one(cache, "probe_*.so")
    with unwritable(cache):
        out, warnings = run_child(cache, "probe")       # valid artefact: still used
        check_numbers(out, "probe", compiled=True)
        assert warnings == []
        assert_loaded_as_recorded(out, cache)
    lib.write_bytes(lib.read_bytes()[:100])
    with unwritable(cache):
        out, warnings = run_child(cache, "probe", "other")
    assert_vm_fallback(out, warnings, "probe", "other")
    assert f"compiled-code cache {cache} is not usable" in warnings[0]
    assert lib.stat().st_size == 100


@needs_cc
@pytest.mark.parametrize("where", ["cache_is_file", "parent_is_file"])
def test_cache_path_not_a_folder(tmp_path: Path, where: str) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder\n")
    cache = blocker if where == "cache_is_file" else blocker / "cache"
    out, warnings = run_child(cache, "probe", "other")
    assert_vm_fallback(out, warnings, "probe", "other")
    assert f"compiled-code cache {cache} is not usable" in warnings[0]
    assert blocker.read_text() == "not a folder\n"


def test_no_compiler(tmp_path: Path) -> None:
    out, warnings = run_child(tmp_path / "cache", "probe", "other", CC="no-such-cc-robocert")
    assert_vm_fallback(out, warnings, "probe", "other")
    assert "no C compiler 'no-such-cc-robocert' found" in warnings[0]
    out, warnings = run_child(tmp_path / "cache", "probe", "other", ROBOCERT_NO_CC="1")
    for kind in ("probe", "other"):
        check_numbers(out, kind, compiled=False)
    assert warnings == [] and not (tmp_path / "cache").exists()


@pytest.mark.skipif(shutil.which("false") is None, reason="needs the false program")
def test_compiler_fails(tmp_path: Path) -> None:
    out, warnings = run_child(tmp_path / "cache", "probe", "other", CC="false")
    assert_vm_fallback(out, warnings, "probe", "other")
    assert "building probe_" in warnings[0] and "failed (exit status 1)" in warnings[0]
    assert not list((tmp_path / "cache").glob("*.so"))
    assert_no_leftovers(tmp_path / "cache")


# -------------------------------------------------------------- the real-time harness
def _halving() -> ca.Function:
    """``(q, qf_start) -> (qf, residual)`` with qf = [q, (qf_start[1] + q) / 2]."""
    q, qs = ca.SX.sym("q", 1), ca.SX.sym("qf_start", 2)
    qf = ca.vertcat(q, 0.5 * (qs[1] + q))
    return ca.Function("halving", [q, qs], [qf, ca.fabs(qf[1] - q)], ["q", "qf_start"],
                       ["qf", "residual"])


@needs_cc
def test_c_loop_harness_checked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                caplog: pytest.LogCaptureFixture) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("ROBOCERT_CACHE", str(cache))

    def bench() -> np.ndarray:
        return realtime.c_loop_benchmark(_halving(), [0.1], [0.1, 0.1], [1e-4], calls=2000,
                                         repeats=1)

    assert np.all(np.isfinite(bench()))
    exe = _one(cache / "cloop", "halving_*.bin")
    record = json.loads(record_path(exe).read_text())
    assert record["sha256"] == _sha(exe) and record["command"][-3:] == ["-o", exe.name, "-lm"]
    exe.write_bytes(_flip(exe.read_bytes()))
    damaged = _sha(exe)
    times = bench()                      # checked before it runs: rebuilt, runs cleanly
    assert times.shape == (1,) and np.all(np.isfinite(times)) and np.all(times > 0)
    assert _sha(exe) != damaged and _sha(exe) == json.loads(record_path(exe).read_text())["sha256"]
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    monkeypatch.setenv("ROBOCERT_CACHE", str(blocker))
    with caplog.at_level(logging.WARNING, logger="robocert.dynamics.backend"):
        assert np.all(np.isfinite(bench())) and np.all(np.isfinite(bench()))
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "the C-loop harness is built uncached" in lines[0], lines
