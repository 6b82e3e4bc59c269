"""The engineer's report (railstab report): its numbers against the commands' JSON, and the page in
a real headless browser (Chromium driven by Playwright; skipped with the reason where either is
missing -- CI installs both)."""

from __future__ import annotations

import json
import math
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest


class _Tables(HTMLParser):
    """Every table's cells (text and data-value) by the table's id, and the page's references."""

    def __init__(self):
        super().__init__()
        self.tables, self.refs, self._id, self._cell, self._row = {}, [], None, None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            if key in a and not a[key].startswith("#"):
                self.refs.append(a[key])
        if tag == "link":
            self.refs.append(a.get("href", "link"))
        if tag == "table":
            self._id = a.get("id")
            self.tables[self._id] = []
        elif tag == "tr" and self._id is not None:
            self._row = []
            self.tables[self._id].append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = [a.get("data-value"), ""]
            self._row.append(self._cell)

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._cell = None
        elif tag == "table":
            self._id = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data


def _report(cli, tmp_path, *extra):
    out = tmp_path / "report.html"
    code, text, err = cli("report", "paper-18-100", "-o", out, "--min-damping", "5%", *extra)
    assert code == 0, err
    assert f"wrote {out}" in text
    return out


def test_the_reports_tables_hold_the_numbers_of_the_json_output(cli, tmp_path):
    out = _report(cli, tmp_path)
    page = out.read_text(encoding="utf-8")
    parsed = _Tables()
    parsed.feed(page)
    assert parsed.refs == []                 # self-contained: nothing fetched at view time
    code, text, _ = cli("modes", "paper-18-100", "--format", "json")
    modes = json.loads(text)["modes"]
    physical = [m for m in modes if m["kind"] == "physical" and m["eigenvalue"][1] >= 0]
    rows = [r for r in parsed.tables["eigenvalue-table"][1:] if r[7][1] == "physical"]
    assert len(rows) == len(physical)
    for row, mode in zip(rows, physical):
        assert json.loads(row[1][0]) == pytest.approx(mode["eigenvalue"], rel=1e-12, abs=1e-12)
        re_text = row[1][1].split(" ")[0]
        assert float(re_text) == pytest.approx(mode["eigenvalue"][0], rel=1e-3, abs=1e-3)
        z = mode["damping_ratio"]
        assert float(row[5][1]) == pytest.approx(100 * z, abs=0.006)          # damping in %
        assert float(row[4][1]) == pytest.approx(z, abs=6e-5)                  # and as a ratio
        p = complex(*mode["eigenvalue"])
        if p.imag:
            assert float(row[3][1]) == pytest.approx(abs(p) / (2 * math.pi), rel=1e-3)   # the undamped frequency
        if mode["eigenvalue"][1] == 0:
            assert row[2][1] == "—" and row[3][1] == "—" and row[6][1] == "real"
    code, text, _ = cli("critical-speed", "paper-18-100", "--all", "--format", "json")
    crossings = json.loads(text)["crossings"]
    table = parsed.tables["crossing-table"][1:]
    assert [float(r[0][0]) for r in table] == pytest.approx([c["speed"] for c in crossings], rel=1e-9)
    # the page's own JSON is the commands'
    doc = json.loads(page.split('id="railstab-data">', 1)[1].split("</script>", 1)[0])
    assert doc["critical_speed"]["critical_speed"] == pytest.approx(crossings[0]["speed"], rel=1e-9)
    assert doc["damping_criterion"]["threshold"] == 0.05
    # the parameters as written, with the file's comments as their sources
    params = {r[0][1]: (r[1][1], r[2][1]) for r in parsed.tables["parameters"][1:]}
    assert params["semi_wheelbase"][0] == "0.925 m" and "18-100" in params["semi_wheelbase"][1]


def test_the_report_command_refuses_bad_requests(cli, tmp_path):
    for argv, message in ((("--min-damping", "5x"), "--min-damping"), (("-o", tmp_path / "r.txt"), ".html"),
                          (("--range", "50:10"), "range"), (("--min-damping", "150%"), "between 0 and 100")):
        code, _, err = cli("report", "cooperrider", *argv)
        assert code == 2 and message in err and "Traceback" not in err, err
    code, text, err = cli("report", "cooperrider", "--format", "json")
    assert code == 0 and json.loads(text)["critical_speed"]["critical_speed"] == pytest.approx(63.126, abs=1e-3)


def _browser():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; CI installs it)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright is not installed (pip install playwright; it is in the test extra)")
    return chromium, sync_playwright


def test_the_report_in_a_real_browser(cli, tmp_path):
    chromium, sync_playwright = _browser()
    out = _report(cli, tmp_path)
    code, text, _ = cli("modes", "paper-18-100", "--format", "json")
    modes = json.loads(text)["modes"]
    shown = [m for m in modes if m["kind"] == "physical" and m["eigenvalue"][1] >= 0]
    errors = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=[
            "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync"])
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            requests = []
            page.on("request", lambda r: requests.append(r.url) if not r.url.startswith(("file:", "data:")) else None)
            page.goto(out.as_uri())
            page.wait_for_load_state("load")
            # the eigenvalue table as the browser renders it holds the JSON's numbers
            cells = page.eval_on_selector_all("#eigenvalue-table tbody tr",
                                              "rows => rows.map(r => [...r.cells].map(c => c.innerText.trim()))")
            phys = [c for c in cells if c[7] == "physical"]
            assert len(phys) == len(shown)
            for c, m in zip(phys, shown):
                assert float(c[5]) == pytest.approx(100 * m["damping_ratio"], abs=0.006)
                if m["eigenvalue"][1]:
                    assert float(c[2]) == pytest.approx(m["frequency_hz"], rel=1e-3)
            # the figures are there and sized
            for sel in ("#figure-sweep svg", "#mode-view"):
                box = page.locator(sel).bounding_box()
                assert box is not None and box["width"] > 400 and box["height"] > 200, (sel, box)
            # every shown mode is selectable; the least stable one first
            options = page.eval_on_selector_all("#mode-select option", "o => o.map(x => x.value)")
            assert [int(v) for v in options] == [m["index"] for m in shown]
            worst = max(shown, key=lambda m: m["eigenvalue"][0])
            assert page.input_value("#mode-select") == str(worst["index"])
            # the animation runs: the bodies move between two frames
            moving = page.locator("#mode-view g.moving").first
            before = moving.get_attribute("transform")
            page.wait_for_timeout(400)
            after = moving.get_attribute("transform")
            assert before != after
            page.select_option("#mode-select", options[-1])
            assert page.inner_text("#mode-info").startswith(f"j = {options[-1]}:")
            png = page.screenshot(full_page=True)
        finally:
            browser.close()
    assert errors == [] and requests == []
    from io import BytesIO

    from PIL import Image

    image = np.asarray(Image.open(BytesIO(png)).convert("L"), dtype=float)
    assert image.shape[0] > 2000 and image.std() > 10          # not blank: text, tables and figures
    (tmp_path / "report.png").write_bytes(png)


def test_the_report_as_pdf(cli, tmp_path):
    if shutil.which("chromium") is None and shutil.which("chromium-browser") is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; CI installs it)")
    out = tmp_path / "report.pdf"
    code, text, err = cli("report", "cooperrider", "--format", "pdf", "-o", out)
    assert code == 0, err
    data = out.read_bytes()
    assert data.startswith(b"%PDF") and len(data) > 50_000
    code, _, err = cli("report", "cooperrider", "--format", "pdf", "-o", tmp_path / "r.html")
    assert code == 2 and ".pdf" in err


def test_a_hostile_model_name_cannot_break_the_page(cli, tmp_path):
    # a name with "<!--<script", "</script>", quotes and & : escaped in the text, and as \\u escapes
    # in the page's JSON, so the scripts still run and the JSON still parses
    text = (Path(__file__).parents[1] / "src" / "railstab" / "models" / "wheelset.toml").read_text(encoding="utf-8")
    hostile = 'B <!--<script> x </script> & "q" \\' + "'"
    lines = [f"name = {json.dumps(hostile)}" if ln.startswith("name = ") and i < 15 else ln
             for i, ln in enumerate(text.splitlines())]
    model = tmp_path / "hostile.toml"
    model.write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "hostile.html"
    code, _, err = cli("report", model, "-o", out)
    assert code == 0, err
    page = out.read_text(encoding="utf-8")
    data = page.split('id="railstab-data">', 1)[1].split("</script>", 1)[0]
    assert json.loads(data)["model"] == hostile and "<!--" not in data
    assert page.count("<script") == 3
    chromium, sync_playwright = _browser()
    errors = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu",
                                     "--disable-background-networking", "--no-first-run"])
        try:
            page_ = browser.new_page()
            page_.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page_.on("pageerror", lambda e: errors.append(str(e)))
            page_.goto(out.as_uri())
            assert page_.eval_on_selector_all("#mode-select option", "o => o.length") > 0
            assert page_.inner_text("h1") == hostile
        finally:
            browser.close()
    assert errors == []


def test_the_report_of_random_models_is_a_whole_page():
    # random planar models (bodies, wheelsets, springs, dampers, rigid joints): the page is built,
    # its eigenvalue table holds every physical mode, and the top view has every body; a model the
    # report cannot serve is refused with a RailstabError, never another exception
    import warnings

    from hypothesis import HealthCheck, assume, given, settings

    from railstab.errors import RailstabError
    from railstab.report.html import build_report
    from test_formulations import _try_build, random_models

    @settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
    @given(random_models())
    def check(raw):
        model = _try_build(raw)
        assume(model is not None)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                rep = build_report(model, vmin=1.0, vmax=50.0, min_damping="5%", points=20)
            except RailstabError:
                return
            page = rep.html()
        parsed = _Tables()
        parsed.feed(page)
        shown = [r for r in parsed.tables["eigenvalue-table"][1:] if r[7][1] == "physical"]
        pairs = [m for m in rep.modal.physical if m.eigenvalue.imag >= 0]
        assert len(shown) == len(pairs)
        view = json.loads(page.split('id="railstab-view">', 1)[1].split("</script>", 1)[0])
        assert {b["name"] for b in view["bodies"]} == {b.name for b in model.bodies}
        assert all(math.isfinite(b["x"]) and math.isfinite(b["y"]) for b in view["bodies"])

    check()
