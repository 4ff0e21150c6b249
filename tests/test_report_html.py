"""report.html: rendering, inlined figures, and the page as a headless Chromium shows it."""

from __future__ import annotations

import base64
import re
import shutil
from html.parser import HTMLParser
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imsave

from rmpbench.cli import main
from rmpbench.report.html import render_html, write_html

SCREENSHOT_MAX_HEIGHT = 20000


class _Page(HTMLParser):
    """The tags of an HTML page that matter here: images, tables, scripts, links, headings."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.missing: list[str] = []
        self.h1: list[str] = []
        self._in: str | None = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag == "h1" or (tag == "span" and attrs.get("class") == "missing-figure"):
            self._in = tag

    def handle_endtag(self, tag):
        if tag == self._in:
            self._in = None

    def handle_data(self, data):
        if self._in == "h1":
            self.h1.append(data)
        elif self._in == "span":
            self.missing.append(data)

    def find(self, tag: str) -> list[dict[str, str | None]]:
        return [attrs for t, attrs in self.tags if t == tag]


def _parse(html: str) -> _Page:
    page = _Page()
    page.feed(html)
    page.close()
    return page


def _decode(uri: str) -> bytes:
    head, _, payload = uri.partition(",")
    assert head == "data:image/png;base64", head
    return base64.b64decode(payload, validate=True)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> Path:
    """A quick run folder (four_petals, E47 and daqp): report.md, figures and report.html."""
    out = tmp_path_factory.mktemp("run")
    code = main(
        ["run", "--scenarios", "four_petals", "--solvers", "E47,daqp", "--quick", "--out", str(out)]
    )
    assert code == 0
    return out


# --------------------------------------------------------------------------- render_html


@pytest.fixture
def tiny_report(tmp_path) -> tuple[str, Path]:
    """A Markdown text with a table, one present image, one missing and a few bad ones."""
    base = tmp_path / "run"
    (base / "figures").mkdir(parents=True)
    rng = np.random.default_rng(0)
    imsave(base / "figures" / "present.png", rng.random((6, 9, 3)))
    (tmp_path / "outside.png").write_bytes((base / "figures" / "present.png").read_bytes())
    text = (
        "# Tiny report\n\n"
        "| solver | time [s] |\n|:--|--:|\n| E47 | 0.12 |\n| daqp | 0.034 |\n\n"
        "![present](figures/present.png)\n\n"
        "![missing](figures/missing.png)\n\n"
        "![outside](../outside.png)\n\n"
        "![remote](https://example.com/x.png)\n\n"
        "message: <class 'ValueError'> & <script>alert(1)</script>\n"
    )
    return text, base


def test_render_html_table_and_inlined_image(tiny_report):
    text, base = tiny_report
    html = render_html(text, base, title="Tiny & <title>")
    page = _parse(html)
    assert html.lstrip().startswith("<!DOCTYPE html>")
    assert "<title>Tiny &amp; &lt;title&gt;</title>" in html
    assert page.h1 == ["Tiny report"]
    assert len(page.find("table")) == 1 and len(page.find("th")) == 2 and len(page.find("td")) == 4
    assert page.find("td")[1].get("style") == "text-align:right"
    imgs = page.find("img")
    assert [i["alt"] for i in imgs] == ["present"]
    assert _decode(imgs[0]["src"]) == (base / "figures" / "present.png").read_bytes()


def test_render_html_missing_and_unsafe_images_become_placeholders(tiny_report):
    text, base = tiny_report
    page = _parse(render_html(text, base, title="t"))
    assert any("figures/missing.png" in m for m in page.missing), page.missing
    # outside base_dir, or on the network: not inlined, not fetched, named in a placeholder
    assert any("../outside.png" in m for m in page.missing), page.missing
    assert any("https://example.com/x.png" in m for m in page.missing), page.missing
    assert len(page.missing) == 3
    # raw HTML in the Markdown (e.g. a solver's message) is shown as text, never run
    assert not page.find("script")


def test_render_html_is_self_contained(tiny_report):
    text, base = tiny_report
    page = _parse(render_html(text, base, title="t"))
    assert not page.find("link") and not page.find("script")
    assert all(i["src"].startswith("data:") for i in page.find("img"))


def test_render_html_percent_encoded_path(tmp_path):
    """markdown-it percent-encodes a path with a space; the file is still found."""
    imsave(tmp_path / "two words.png", np.zeros((3, 3, 3)))
    page = _parse(render_html("![spaced](<two words.png>)\n", tmp_path, title="t"))
    assert not page.missing
    assert _decode(page.find("img")[0]["src"]) == (tmp_path / "two words.png").read_bytes()


def test_template_ships_with_the_package():
    assert (files("rmpbench.report") / "templates" / "report.html.j2").is_file()


def test_write_html_beside_report_md(tiny_report):
    text, base = tiny_report
    (base / "report.md").write_text(text)
    path = write_html(base / "report.md")
    assert path == base / "report.html"
    assert "<title>Tiny report</title>" in path.read_text()


# --------------------------------------------------------------------------- a run's page


@pytest.mark.slow
def test_run_writes_self_contained_report_html(quick_run):
    md = (quick_run / "report.md").read_text()
    html_path = quick_run / "report.html"
    assert html_path.is_file()
    page = _parse(html_path.read_text())
    assert page.h1 == [md.splitlines()[0].removeprefix("# ")]
    assert not page.missing
    imgs = page.find("img")
    assert len(imgs) == md.count("![") > 0
    for img in imgs:
        assert img["src"].startswith("data:image/png;base64,")
    delimiter_rows = re.findall(r"^\|[-:| ]+\|$", md, flags=re.MULTILINE)
    assert len(page.find("table")) == len(delimiter_rows) > 0


# --------------------------------------------------------------------------- the browser


def _browser() -> tuple[str, str]:
    """Paths of the system's Chromium and chromedriver, or skip the test."""
    browser = next(
        filter(None, map(shutil.which, ("chromium", "chromium-browser", "google-chrome"))), None
    )
    driver = shutil.which("chromedriver")
    if browser is None or driver is None:
        pytest.skip(
            "no Chromium/chromedriver on PATH (Debian: apt-get install chromium chromium-driver);"
            " report.html is not checked in a browser"
        )
    return browser, driver


@pytest.mark.slow
def test_report_html_in_headless_chromium(quick_run, tmp_path):
    browser, driver_path = _browser()
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
        "--window-size=1280,1000",
    ):
        options.add_argument(arg)
    # an explicit driver path: Selenium Manager is never asked to download anything
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        driver.set_page_load_timeout(120)
        driver.get((quick_run / "report.html").resolve().as_uri())
        state = driver.execute_script(
            "return {ready: document.readyState,"
            " imgs: Array.from(document.images).map(i => ({src: i.currentSrc || i.src,"
            "   complete: i.complete, w: i.naturalWidth, h: i.naturalHeight, alt: i.alt})),"
            " resources: performance.getEntriesByType('resource').map(e => e.name)}"
        )
        assert state["ready"] == "complete"
        assert state["imgs"], "the report has figures"
        for img in state["imgs"]:
            assert img["src"].startswith("data:image/png;base64,"), img["src"][:80]
            assert img["complete"] and img["w"] > 0 and img["h"] > 0, img["alt"]
        assert [r for r in state["resources"] if not r.startswith("data:")] == []

        first_heading = (quick_run / "report.md").read_text().splitlines()[0].removeprefix("# ")
        assert driver.find_element(By.TAG_NAME, "h1").text == first_heading
        assert driver.title == first_heading

        # the first screen: the verdict, stating its accuracy, then the front
        sections = [h.text for h in driver.find_elements(By.TAG_NAME, "h2")]
        assert sections[:2] == ["Verdict", "The time–accuracy front"], sections[:4]
        verdict = driver.find_element(By.XPATH, "//h2[text()='Verdict']/following-sibling::ul")
        lines = [li.text for li in verdict.find_elements(By.TAG_NAME, "li")]
        assert lines and all("‖x − x*‖∞ ≤ 1e-06" in line for line in lines), lines
        assert any(line.startswith("compiled") and "the fastest is" in line for line in lines)
        front = driver.find_element(By.CSS_SELECTOR, "img[alt='front']")
        top = driver.execute_script("return arguments[0].getBoundingClientRect().top", front)
        assert top < 1000, f"the front starts {top:.0f} px down, below the first screen"

        # a full-page screenshot: the viewport as tall as the page. The window's outer size
        # includes a frame even when headless, so the window is grown by that frame.
        page_height = driver.execute_script(
            "return Math.ceil(document.documentElement.getBoundingClientRect().height)"
        )
        frame = driver.execute_script("return window.outerHeight - window.innerHeight")
        viewport = min(int(page_height), SCREENSHOT_MAX_HEIGHT)
        driver.set_window_size(1280, viewport + int(frame))
        inner = driver.execute_script("return [window.innerWidth, window.innerHeight]")
        assert inner == [1280, viewport], (inner, viewport)
        shot = quick_run / "report.png"
        assert driver.save_screenshot(str(shot))
    finally:
        driver.quit()
    assert shot.is_file() and shot.stat().st_size > 10_000
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
