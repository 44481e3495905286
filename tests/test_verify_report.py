"""The compliance report: self-contained HTML that opens in a headless browser, JSON that matches it."""

from __future__ import annotations

import base64
import copy
import io
import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import jsonschema
import matplotlib.image as mpimg
import pytest

from planner.plan import plan_from_dict
from verify.campaign.parsing import load_campaign
from verify.plan_rechecks import plan_checks
from verify.report import REPORT_SCHEMA, build_report, write_report
from verify.runs.runner import RunnerOptions, run_campaign
from verify.store import CampaignStore
from verify.report_rows import run_verdicts, worst

from verify_fixtures import TINY_CAMPAIGN, run_cli, write_campaign

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync")


class _ReportParser(HTMLParser):
    """Collects every <img> src and the cells of the verdict table."""

    def __init__(self):
        super().__init__()
        self.images: list[str] = []
        self.rows: dict[str, dict[str, int]] = {}
        self._in_table = False
        self._row: str | None = None
        self._cell: str | None = None
        self._text = ""

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src", ""))
        elif tag == "table" and a.get("id") == "verdict-table":
            self._in_table = True
        elif self._in_table and tag == "tr" and "data-row" in a:
            self._row = a["data-row"]
            self.rows[self._row] = {}
        elif self._in_table and self._row and tag == "td" and "data-verdict" in a:
            self._cell, self._text = a["data-verdict"], ""

    def handle_data(self, data):
        if self._cell:
            self._text += data

    def handle_endtag(self, tag):
        if tag == "td" and self._cell:
            self.rows[self._row][self._cell] = int(self._text.strip())
            self._cell = None
        elif tag == "table" and self._in_table:
            self._in_table = False


def parse_report_html(text: str) -> _ReportParser:
    parser = _ReportParser()
    parser.feed(text)
    return parser


def undecodable_images(srcs: list[str]) -> list[str]:
    """The <img> sources that are not a base64 PNG data URI that decodes to an image."""
    bad = []
    for src in srcs:
        prefix = "data:image/png;base64,"
        if not src.startswith(prefix):
            bad.append(src[:40])
            continue
        try:
            raw = base64.b64decode(src[len(prefix):], validate=True)
            pixels = mpimg.imread(io.BytesIO(raw), format="png")
        except Exception:
            bad.append(src[:40])
            continue
        if not raw.startswith(b"\x89PNG") or pixels.shape[0] < 50 or pixels.shape[1] < 50:
            bad.append(src[:40])
    return bad


def table_mismatches(parsed: _ReportParser, doc: dict) -> list[str]:
    out = []
    want = {r["row"]: {k: r[k] for k in ("PASS", "FAIL", "INCONCLUSIVE", "not_checked")} for r in doc["verdict_table"]}
    if set(want) != set(parsed.rows):
        out.append(f"rows differ: {sorted(set(want) ^ set(parsed.rows))}")
    for key in set(want) & set(parsed.rows):
        if want[key] != parsed.rows[key]:
            out.append(f"{key}: html {parsed.rows[key]} != json {want[key]}")
    return out


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    campaign = load_campaign(write_campaign(tmp, TINY_CAMPAIGN))
    run_campaign(campaign, RunnerOptions(output_dir=tmp / "out", progress=False, command_line="pytest report"),
                 echo=lambda s: None)
    return tmp / "out"


def test_report_files_and_schema(campaign_dir):
    doc = json.loads((campaign_dir / "report.json").read_text())
    jsonschema.validate(doc, REPORT_SCHEMA.document())
    assert doc["status_counts"] == {"pending": 0, "running": 0, "done": 2, "failed": 2}
    assert doc["overall"]["PASS"] == 2 and doc["overall"]["failed_runs"] == 2
    rows = {r["row"]: r for r in doc["verdict_table"]}
    speed = rows["planner:speed"]
    assert (speed["PASS"], speed["FAIL"], speed["INCONCLUSIVE"], speed["not_checked"]) == (2, 0, 0, 2)
    assert "planner:covertness[robust bound (P2b)]" in rows
    assert {w["row"] for w in doc["worst_cases"]} == set(rows)
    prov = doc["provenance"]
    assert prov["sessions"][0]["command_line"] == "pytest report"
    assert "r_W = [15, 500]" in prov["campaign_text"] and prov["seeds"] == [7]
    assert prov["versions"]["cvxpy"] and prov["machine"]["cpu_count"] and "commit" in prov["git"]
    md = (campaign_dir / "report.md").read_text()
    assert "| speed <= V_max (plan re-check) | 2 | 0 | 0 | 2 |" in md
    bad = copy.deepcopy(doc)
    bad["verdict_table"][0]["PASS"] = "two"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, REPORT_SCHEMA.document())


def test_html_images_decode_and_verdict_table_matches_json(campaign_dir):
    html = (campaign_dir / "report.html").read_text()
    doc = json.loads((campaign_dir / "report.json").read_text())
    parsed = parse_report_html(html)
    assert len(parsed.images) == 4 * 2  # four figures for each of the two runs with a plan
    assert undecodable_images(parsed.images) == []
    assert table_mismatches(parsed, doc) == []
    assert "src=\"http" not in html and "<link" not in html  # self-contained
    # negative controls: the checks catch a broken image and a wrong count
    broken = parsed.images[0][:40] + "AAAA" + parsed.images[0][60:]
    assert undecodable_images([broken, "figure.png"]) != []
    wrong = copy.deepcopy(doc)
    wrong["verdict_table"][0]["PASS"] += 1
    assert table_mismatches(parsed, wrong) != []


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _dump_dom(browser: str, page: Path, profile: Path) -> subprocess.CompletedProcess:
    return subprocess.run([browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr",
                           "--v=0", "--dump-dom", page.resolve().as_uri()],
                          capture_output=True, text=True, timeout=90)


@pytest.mark.timeout(240)
def test_html_opens_in_a_headless_browser_without_errors_or_missing_images(campaign_dir, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium binary (install Debian's package: apt-get install -y chromium)")
    res = _dump_dom(browser, campaign_dir / "report.html", tmp_path / "profile")
    assert res.returncode == 0, res.stderr[-2000:]
    dom = parse_report_html(res.stdout)
    assert 'data-images="8"' in res.stdout and 'data-broken-images="0"' in res.stdout
    assert "Uncaught" not in res.stderr and "ERR_FILE_NOT_FOUND" not in res.stderr
    assert table_mismatches(dom, json.loads((campaign_dir / "report.json").read_text())) == []
    # negative control: the same page with one corrupted figure is reported broken by the browser
    html = (campaign_dir / "report.html").read_text()
    corrupted = tmp_path / "corrupted.html"
    corrupted.write_text(html.replace("data:image/png;base64,iVBOR", "data:image/png;base64,AAAAA", 1))
    res = _dump_dom(browser, corrupted, tmp_path / "profile2")
    assert 'data-broken-images="1"' in res.stdout


def test_report_counts_a_failing_check_with_its_slot_and_margin(campaign_dir, tmp_path):
    """Aggregation on a real negative: the planner re-check of a plan made infeasible by hand."""
    copy_dir = tmp_path / "tampered"
    shutil.copytree(campaign_dir, copy_dir)
    with CampaignStore.open_dir(copy_dir, must_exist=True) as store:
        row = next(store.rows(["done"]))
        doc = copy.deepcopy(row["plan"])
        doc["P_S"][2] *= 5.0  # slot 3 now over its covert cap
        checks = plan_checks(plan_from_dict(doc, allow_edited=True), doc)
        record = {"run_id": row["run_id"], "status": "done", "plan": doc, "metrics": row["metrics"],
                  "planner_checks": {"checks": checks, "overall": worst(c["verdict"] for c in checks)}}
        record["verdicts"] = run_verdicts(record)
        record["overall"] = worst(record["verdicts"].values())
        store.conn.execute("UPDATE runs SET status = 'running' WHERE run_id = ?", (row["run_id"],))
        store.record_result(record)
    paths = write_report(copy_dir)
    rep = json.loads(paths["json"].read_text())
    rows = {r["row"]: r for r in rep["verdict_table"]}
    cov = rows["planner:covertness[robust bound (P2b)]"]
    assert (cov["PASS"], cov["FAIL"]) == (1, 1)
    worst_cov = next(w for w in rep["worst_cases"] if w["row"] == cov["row"])
    assert worst_cov["verdict"] == "FAIL" and worst_cov["worst_slot"] == 3 and worst_cov["margin"] < 0
    assert rep["overall"]["FAIL"] == 1
    parsed = parse_report_html(paths["html"].read_text())
    assert table_mismatches(parsed, rep) == []


def test_report_cli(campaign_dir, tmp_path):
    target = tmp_path / "again"
    shutil.copytree(campaign_dir, target)
    (target / "report.html").unlink()
    res = run_cli("report", str(target))
    assert res.returncode == 0, res.stderr
    assert "report:" in res.stdout and (target / "report.html").exists()
    doc, rows = build_report(target)
    assert len(rows) == 4 and doc["campaign"]["name"] == "tiny"
