"""report.html of `robocert run`: one self-contained page, checked as HTML and in Chromium."""

from __future__ import annotations

import base64
import copy
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robocert.io import read_json
from robocert.pipeline.run import read_report_inputs, run_task
from robocert.report.html import render_report
from robocert.tasks import load_task

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CHROMIUM = Path("/usr/bin/chromium")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class Page(HTMLParser):
    """Tags, attributes and the text of every table, by a real HTML parser."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.tables: dict[str, list[list[str]]] = {}
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._row: list[str] = []
        self.text: list[str] = []
        self.open: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))
        if tag not in ("meta", "img", "br"):
            self.open.append(tag)
        if tag == "table":
            self._table = dict(attrs).get("id") or f"table{len(self.tables)}"
            self.tables[self._table] = []
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        assert self.open and self.open[-1] == tag, f"</{tag}> closes <{self.open[-1:]}>"
        self.open.pop()
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._table is not None:
            self.tables[self._table].append(self._row)
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def parse(text: str) -> Page:
    page = Page()
    page.feed(text)
    page.close()
    return page


@pytest.fixture(scope="module")
def circle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The RPDR circle task run end to end (domain certificate, plan, simulation)."""
    out = tmp_path_factory.mktemp("circle")
    run_task(load_task(EXAMPLES / "tasks" / "rpdr_circle.toml"), out)
    return out


def test_the_page_parses_and_holds_every_stage(circle: Path) -> None:
    page = parse((circle / "report.html").read_text(encoding="utf-8"))
    assert not page.open, f"unclosed tags {page.open}"
    verdicts = page.tables["verdict-table"]
    assert verdicts[0] == ["stage", "verdict", "details"]
    by_stage = {row[0]: row for row in verdicts[1:]}
    cert = read_json(circle / "certificate.json")
    plan = read_json(circle / "plan.json")
    sim = read_json(circle / "simulation.json")
    assert cert["proven"] and plan["verified"] and sim["verdict"] == "pass"
    assert by_stage["certificate"][1] == "proven"
    assert by_stage["plan"][1] == "verified"
    assert by_stage["simulation"][1] == "pass"
    assert by_stage["simulation"][2] == "within the guarantee"
    # the bounds table carries the certificate's numbers (6 significant digits)
    bounds = {row[0]: row for row in page.tables["bounds"][1:]}
    assert bounds["c1"][1] == f"{cert['c1']['value']:.6g}" and bounds["c1"][2] == "proven"
    assert bounds["c2"][4] == f"{cert['c2']['attained']:.6g}"
    text = "".join(page.text)
    assert f"{plan['duration']:.6g}" in text and f"{plan['qdot_norm_max']:.6g}" in text
    # the seed's printed c1 of section 5.7 beside ours
    seeds = {row[0]: row for row in page.tables["seed-table"][1:]}
    c1 = seeds["c1 = max ||psi_q'^-1|| on the manifold in D'"]
    assert c1[2] == "5.7" and f"{cert['c1']['attained']:.4f}" in c1[5]
    # the robot's parameter table: the masses of its links as in rpdr.toml
    links = next(rows for rows in page.tables.values() if rows and rows[0][:2] == ["chain",
                                                                                  "name"])
    mass = links[0].index("mass")
    assert [row[mass] for row in links[1:]] == ["0.2451", "0.2611", "0.2352", "0.2611"]


def test_every_figure_is_embedded_and_nothing_is_fetched(circle: Path) -> None:
    text = (circle / "report.html").read_text(encoding="utf-8")
    page = parse(text)
    imgs = [attrs for tag, attrs in page.tags if tag == "img"]
    expected = (["domain_manifold.png"] + read_json(circle / "plan.json")["plots"]
                + read_json(circle / "simulation.json")["plots"])
    assert sorted(a["alt"] or "" for a in imgs) == sorted(expected)
    for attrs in imgs:
        src = attrs["src"] or ""
        assert src.startswith("data:image/png;base64,"), src[:40]
        data = base64.b64decode(src.split(",", 1)[1])
        assert data[:8] == PNG_MAGIC
        assert data == (circle / (attrs["alt"] or "")).read_bytes()
    for tag, attrs in page.tags:
        assert tag not in ("script", "link", "iframe", "object", "embed"), tag
        for key in ("src", "href", "srcset", "action", "data"):
            value = attrs.get(key)
            if value is not None:
                assert value.startswith(("data:", "#")), f"<{tag} {key}={value[:60]}>"
    lowered = text.lower()
    for scheme in ("http://", "https://", "file://", "ftp://"):
        assert scheme not in lowered, scheme
    assert "@import" not in lowered and "url(" not in lowered


def test_unproven_bounds_and_markup_in_inputs(circle: Path) -> None:
    inputs = read_report_inputs(circle)
    cert: dict[str, Any] = copy.deepcopy(inputs.certificate or {})
    cert["c2"]["proven"] = False
    cert["proven"] = False
    inputs.certificate = cert
    sim = copy.deepcopy(inputs.simulation or {})
    sim["title"] = "<script>alert(1)</script> & co"
    inputs.simulation = sim
    text = render_report(inputs)
    page = parse(text)
    verdicts = {row[0]: row for row in page.tables["verdict-table"][1:]}
    assert verdicts["certificate"][1] == "NOT PROVEN: c2"
    assert "c2 = " in verdicts["certificate"][2] and "NOT PROVEN" in verdicts["certificate"][2]
    bounds = {row[0]: row for row in page.tables["bounds"][1:]}
    assert bounds["c2"][2] == "NOT PROVEN" and bounds["c1"][2] == "proven"
    assert "<script>" not in text and "&lt;script&gt;alert(1)&lt;/script&gt; &amp; co" in text


def _chromium() -> Path:
    """/usr/bin/chromium, installed with apt-get when missing (as root), else a skip."""
    if CHROMIUM.is_file():
        return CHROMIUM
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        pytest.skip("chromium is not installed (/usr/bin/chromium) and this user cannot "
                    "install it (apt-get install -y chromium needs root)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    try:
        # a new machine has no package lists yet: update them once, then install
        subprocess.run(["apt-get", "update", "-q"], check=True, capture_output=True,
                       timeout=600, env=env)
        subprocess.run(["apt-get", "install", "-y", "-q", "chromium"], check=True,
                       capture_output=True, timeout=900, env=env)
    except (subprocess.SubprocessError, OSError) as exc:
        pytest.skip(f"chromium is not installed and apt-get install -y chromium failed "
                    f"(no network?): {exc}")
    if not CHROMIUM.is_file():
        pytest.skip("apt-get install -y chromium did not provide /usr/bin/chromium")
    return CHROMIUM


def test_chromium_renders_the_report(circle: Path, tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    browser = _chromium()
    flags = [str(browser), "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
             "--window-size=1200,1600"]
    url = (circle / "report.html").resolve().as_uri()
    dom = subprocess.run([*flags, "--dump-dom", url], capture_output=True, text=True,
                         timeout=180, check=True).stdout
    page = parse(dom)
    assert "verdict-table" in page.tables
    assert [row[1] for row in page.tables["verdict-table"][1:]] == ["proven", "verified",
                                                                    "pass"]
    source = parse((circle / "report.html").read_text(encoding="utf-8"))
    for tag in ("img", "svg"):
        want = [a.get("src") for t, a in source.tags if t == tag]
        assert [a.get("src") for t, a in page.tags if t == tag] == want, tag
    assert len([t for t, _ in page.tags if t == "img"]) == 7

    shot = tmp_path / "report.png"
    subprocess.run([*flags, f"--screenshot={shot}", url], capture_output=True,
                   timeout=180, check=True)
    assert shot.read_bytes()[:8] == PNG_MAGIC
    pixels = mpimg.imread(shot)
    assert pixels.shape[0] == 1600 and pixels.shape[1] == 1200
    colours = np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)
    assert len(colours) > 16  # text, tables and figures, not a blank page
