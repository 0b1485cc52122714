"""``robocert check DIR``: verify the proofs of the certificate in DIR, without searching.

Reads ``DIR/certificate.json`` (digest and manifest checked), the robot file its
``source`` block names (its SHA-256 must be the recorded one) and the proofs beside it
(``proofs.json`` and ``proofs.npz``, :mod:`robocert.certifier.proof_record`, digests and
manifest checked), and checks every proven bound: of a serial certificate
(:func:`robocert.certifier.proof_check.check_proofs`) or of the domain certificate of a
closed chain (c1, c2, c2 over D' and the derived radii, of a full or an actuated cover,
:func:`robocert.certifier.proof_check_domain.check_domain_proofs`; a certificate with a
speed map has bounds without recorded proofs: exit 3).

Exit codes (:attr:`CheckReport.exit_code`): 0 every proven bound confirmed; 1 a proof
failed (also when the proof files are edited, replaced or damaged: every bound then fails
with that reason); 3 nothing failed but a proven bound has no proof recorded (e.g. no
``proofs.json``: a certificate written before proofs were kept); 2 (raised as a
:class:`~robocert.errors.RobocertError`) bad input: DIR is not a readable folder, holds
no intact serial or domain certificate, or its robot file is missing or changed.

:func:`require_checked` refuses a certificate that is not all confirmed, for
``plan``/``simulate --require-checked`` and for ``require_checked = true`` in a task's
``[plan]`` or ``[simulate]`` section (the message names which asked).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from robocert.certifier.domain_certificate import DomainCertificate
from robocert.certifier.proof_check import BoundCheck, check_proofs
from robocert.certifier.proof_check_domain import check_domain_proofs
from robocert.certifier.proof_record import PROOFS_JSON, read_proofs, read_unrecorded
from robocert.certifier.serial_certificate import SerialCertificate
from robocert.dynamics import load_robot
from robocert.dynamics.closed import ClosedChainRobot
from robocert.dynamics.serial import SerialRobot
from robocert.errors import CertificateError, StageFileError
from robocert.io import read_stage_json
from robocert.provenance import StageDoc, robot_sha256

__all__ = ["CheckReport", "check_folder", "require_checked", "task_requires_checked",
           "REQUIRE_KEY", "EXIT_CONFIRMED", "EXIT_FAILED", "EXIT_NO_PROOF"]

#: The key of a task's [plan] and [simulate] sections that asks for a checked certificate.
REQUIRE_KEY = "require_checked"
#: Every proven bound confirmed.
EXIT_CONFIRMED = 0
#: A proof failed.
EXIT_FAILED = 1
#: Nothing failed, but a proven bound has no proof recorded.
EXIT_NO_PROOF = 3


@dataclass
class CheckReport:
    """The outcome of ``robocert check``.

    Attributes:
        folder: the folder checked.
        robot: the robot's name.
        checks: one :class:`BoundCheck` per bound of the certificate, in its order.
        time_s: wall time of the whole check (s).
    """

    folder: Path
    robot: str
    checks: list[BoundCheck] = field(default_factory=list)
    time_s: float = 0.0

    def count(self, status: str) -> int:
        """How many bounds have ``status``."""
        return sum(c.status == status for c in self.checks)

    @property
    def exit_code(self) -> int:
        """0, 1 or 3 (see the module docstring)."""
        if self.count("failed"):
            return EXIT_FAILED
        if self.count("no proof"):
            return EXIT_NO_PROOF
        return EXIT_CONFIRMED

    def lines(self) -> list[str]:
        """The report printed by the command: one line per bound, then a summary."""
        out = [f"check {self.folder / 'certificate.json'} ({self.robot}):"]
        width = max((len(c.name) for c in self.checks), default=0)
        for c in self.checks:
            status = c.status.upper() if c.status == "failed" else c.status
            out.append(f"  {c.name:<{width}}  {status} ({c.time_s:.2f} s): {c.message}")
        out.append(f"{self.count('confirmed')} confirmed, {self.count('failed')} failed, "
                   f"{self.count('no proof')} without proof, {self.count('not proven')} not "
                   f"proven ({self.time_s:.2f} s)")
        return out


def _robot(doc: StageDoc, path: Path, cls: type, what: str) -> Any:
    """The certificate's robot (an instance of ``cls``, a ``what`` robot), refused when
    its file is missing or changed."""
    src = doc.section("source")
    robot_file = Path(src.string("robot_file"))
    if not robot_file.is_file():
        raise CertificateError(f"{path}: its robot file {robot_file} is missing; the proofs "
                               "are checked against the robot they were made for")
    if robot_sha256(robot_file) != src.string("robot_sha256"):
        raise CertificateError(f"{path}: its robot file {robot_file} changed since it was "
                               "certified; run robocert certify again")
    robot = load_robot(robot_file)
    if not isinstance(robot, cls):
        raise CertificateError(f"{path}: {robot_file} is not a {what} robot")
    return robot


def _unrecorded(folder: Path) -> dict[str, str]:
    """The bounds the proof file says have no recorded proof ({} when it cannot be read:
    :func:`check_folder` reports that)."""
    try:
        return read_unrecorded(folder)
    except (FileNotFoundError, StageFileError):
        return {}


def check_folder(folder: str | Path, processes: int = 2) -> CheckReport:
    """Check the proofs of the serial or domain certificate in ``folder``, the enclosures
    re-evaluated in ``processes`` worker processes (at most the cores; the outcome does
    not depend on it).

    Raises:
        StageFileError: ``folder`` is not a readable folder, or its certificate.json is
            missing, edited or not the committed file.
        CertificateError: not a serial or domain certificate (or not a valid one), or its
            robot file is missing or changed.
    """
    t0 = time.perf_counter()
    folder = Path(folder)
    if not folder.is_dir():
        raise StageFileError(folder, "", "", "not a folder (give the --out folder of "
                                             "robocert certify)")
    path = folder / "certificate.json"
    doc = read_stage_json(path)
    kind = doc.lookup("kind", None)
    cert: Any
    if kind == "serial":
        cert = SerialCertificate.from_dict(dict(doc))
        robot = _robot(doc, path, SerialRobot, "serial")
        check: Any = check_proofs
        why = "written before proofs were kept?"
    elif kind == DomainCertificate.kind:
        cert = DomainCertificate.from_dict(dict(doc))
        robot = _robot(doc, path, ClosedChainRobot, "closed-chain")
        check = partial(check_domain_proofs, unrecorded=_unrecorded(folder))
        why = "written before proofs were kept?"
    else:
        raise CertificateError(f"{path}: a {kind} certificate; robocert check verifies the "
                               "proofs of serial and domain (parallel) certificates")
    processes = max(1, min(processes, os.cpu_count() or 1))
    proofs, missing = None, ""
    try:
        proofs = read_proofs(folder)
    except FileNotFoundError:
        missing = f"no {PROOFS_JSON} beside the certificate ({why}); run robocert certify again"
    except StageFileError as exc:
        report = CheckReport(folder, cert.robot, [
            BoundCheck(c.name, "failed", str(exc)) if c.status == "no proof" else c
            for c in check(robot, cert, None)])
        report.time_s = time.perf_counter() - t0
        return report
    report = CheckReport(folder, cert.robot, check(robot, cert, proofs, missing,
                                                   processes=processes))
    report.time_s = time.perf_counter() - t0
    return report


def require_checked(folder: str | Path, processes: int = 2,
                    asked_by: str = "--require-checked") -> CheckReport:
    """:func:`check_folder`, refusing a certificate whose proofs are not all confirmed.

    Args:
        folder: the output folder holding certificate.json.
        processes: as :func:`check_folder`.
        asked_by: what asked for the check, named in the refusal (the command-line
            flag, or the task file, section and key of ``require_checked = true``).

    Raises:
        CertificateError: a bound failed, has no proof or is not proven (names the first
            one), or the folder holds no certificate.json.
        StageFileError: as :func:`check_folder`.
    """
    folder = Path(folder)
    if not (folder / "certificate.json").exists():
        raise CertificateError(f"{folder}: no certificate.json to check ({asked_by}); run "
                               "robocert certify into this folder first")
    report = check_folder(folder, processes)
    # a bound with nothing to check (not proven) is not a checked bound either
    bad = [c for c in report.checks if c.status != "confirmed"]
    if bad:
        raise CertificateError(f"{folder / 'certificate.json'}: not checked "
                               f"({asked_by}): {bad[0].name} {bad[0].status}: "
                               f"{bad[0].message}")
    return report


def task_requires_checked(task: Any, section: str, folder: str | Path,
                          processes: int = 2) -> CheckReport | None:
    """:func:`require_checked` on ``folder`` when the task's ``[section]`` sets
    ``require_checked = true`` (the refusal names the task file, the section and the key);
    None when it does not ask.

    Raises:
        TaskFileError: ``require_checked`` is not a boolean.
        CertificateError, StageFileError: as :func:`require_checked`.
    """
    if not task.reader(section).boolean(REQUIRE_KEY, False):
        return None
    return require_checked(folder, processes,
                           asked_by=f"{task.source}: [{section}]: field '{REQUIRE_KEY}' = true")
