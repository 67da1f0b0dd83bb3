"""`ehss report`: the page of a config and of a run folder, self-contained, escaped, and rendered
by headless Chromium with every section and image showing.

The config's report is built once (examples/bench.toml, firmware for the default target;
about 15 s) and shared by the tests that read it.
"""

from __future__ import annotations

import base64
import hashlib
import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from ehss.cli.main import main
from ehss.config import load
from ehss.codegen.generate import generate
from ehss.codegen.writer import write_files
from ehss.report.content import SECTIONS, PNG_MAGIC, Plot, Report, Section, Table
from ehss.report.page import render_page

from .conftest import CONFIGS, missing_tool

WINDOW = (1280, 4000)
HOSTILE = "<script>alert(1)</script>"


class Page(HTMLParser):
    """What the tests read from a page: the text of each section, the attributes of every
    tag, the class names seen per section."""

    def __init__(self, html: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: dict[str, str] = {}
        self.classes: dict[str, set[str]] = {}
        self._section: str | None = None
        self.feed(html)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "section":
            self._section = a.get("id") or ""
            self.text[self._section] = ""
            self.classes[self._section] = set()
        elif self._section is not None and a.get("class"):
            self.classes[self._section].update((a["class"] or "").split())

    def handle_endtag(self, tag: str) -> None:
        if tag == "section":
            self._section = None

    def handle_data(self, data: str) -> None:
        if self._section is not None:
            self.text[self._section] += data

    def attrs(self, tag: str) -> list[dict[str, str | None]]:
        return [a for t, a in self.tags if t == tag]


@pytest.fixture(scope="module")
def config_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "sub" / "report.html"
    assert main(["report", str(CONFIGS["bench"]), "-o", str(out)]) == 0
    return out


def _run_dir(tmp: Path, summary: object) -> Path:
    """A run folder: the generated C of the bench in gen/, a crafted summary in sim/ beside one
    real PNG (drawn by matplotlib) and one file that only claims to be a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = tmp / "run"
    write_files(generate(load(CONFIGS["bench"])), run / "gen")
    (run / "sim").mkdir(parents=True)
    (run / "sim" / "summary.json").write_text(json.dumps(summary))
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(run / "sim" / "line.png")
    plt.close(fig)
    (run / "sim" / "fake.png").write_text("<svg onload=alert(1)>")
    return run


def test_config_report_has_every_section_with_its_data(config_report: Path) -> None:
    page = Page(config_report.read_text())
    assert list(page.text) == list(SECTIONS)
    assert all("not-run" not in page.classes[s] for s in SECTIONS if s != "identification"), \
        "a config's report runs every section"
    # the bench config was not fitted: its identification section says so
    assert "not-run" in page.classes["identification"]
    assert "not fitted: no bench.identify.json beside the config" in page.text["identification"]
    cfg = load(CONFIGS["bench"])
    files = generate(cfg)
    for name, text in files.items():       # every generated file with its size and hash
        assert name in page.text["files"]
        assert hashlib.sha256(text.encode()).hexdigest() in page.text["files"]
    proof = json.loads(files["manifest.json"])["proof"]
    for row in proof:                      # every quantity with its proven range
        assert f"{row['hi']:,}" in page.text["quantities"], row["name"]
    assert "verdict-PASS" in page.classes["verify"]
    assert "8,388,608" in page.text["verify"]        # the vectors of the envelope
    for key in ("max_abs_error_mm", "rms_error_mm", "compensator on", "compensator off"):
        assert key in page.text["closed-loop"]
    top = page.text["verdict"]            # what the reader decides on comes first
    assert "verdict-PASS" in page.classes["verdict"]
    for words in ("generated C against the double model", "closed loop", "firmware aims",
                  "laminar flow (Re < R_c)", "paper max error", "P_S 5 MPa"):
        assert words in top, words
    assert "{" not in config_report.read_text().split("<body>", 1)[1], "a raw dictionary"
    for frame_id in ("0x101", "0x102", "0x111", "0x201", "0x301"):
        assert frame_id in page.text["can"]
    assert "Pa" in page.text["can"] and "UCmd" in page.text["can"]
    # the bus load of manifest.json, and the periods of the DBC in microseconds
    assert "Bus load at 1000000 bit/s" in page.text["can"] and "54.13" in page.text["can"]
    assert "period us" in page.text["can"] and "100,000" in page.text["can"]
    fw = page.text["firmware"]
    assert "cortex-m3" in fw and "ehss_ctrl.o" in fw and "Instructions per call" in fw
    assert "cortex-m4f" not in fw          # only the target asked for (the default)


def test_report_is_self_contained(config_report: Path) -> None:
    html = config_report.read_text()
    page = Page(html)
    assert not page.attrs("script") and not page.attrs("link") and not page.attrs("iframe")
    for _tag, a in page.tags:
        for k in ("src", "href", "srcset", "poster", "data"):
            v = a.get(k)
            if v is not None:
                assert k in ("src", "href"), f"unexpected {k}={v[:40]}"
                assert v.startswith("#" if k == "href" else "data:image/png;base64,"), v[:60]
    assert "http:" not in html and "https:" not in html and "url(" not in html
    imgs = page.attrs("img")
    assert len(imgs) == 3                  # position, error, pressures of sine-heavy-load
    for a in imgs:
        data = base64.b64decode((a["src"] or "").split(",", 1)[1], validate=True)
        assert data.startswith(PNG_MAGIC)
    hrefs = {a["href"] for a in page.attrs("a")}
    assert hrefs == {f"#{s}" for s in SECTIONS}, "the navigation links every section"


def _chromium() -> str:
    exe = shutil.which("chromium")
    if exe is None:
        missing_tool("chromium not found (Debian package chromium)")
    return exe


def _run_chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([_chromium(), "--headless=new", "--no-sandbox", "--disable-gpu",
                           f"--user-data-dir={profile}", "--virtual-time-budget=10000", *args],
                          capture_output=True, text=True, timeout=180)


# Appended to a copy of the page: once everything loaded, each section's rendered height and,
# for each image, its decoded width and the share of its pixels that are opaque once drawn
# (a PNG cut short decodes to its full size but leaves the rest transparent) go into data
# attributes that --dump-dom shows.
CHECK_SCRIPT = """
<img id="not-a-png" src="data:image/png;base64,AAAA" alt="">
<script>
window.addEventListener("load", async () => {
  for (const s of document.querySelectorAll("section"))
    s.dataset.renderedHeight = Math.round(s.getBoundingClientRect().height);
  for (const i of document.querySelectorAll("img")) {
    i.dataset.decodedWidth = i.complete ? i.naturalWidth : -1;
    if (!i.naturalWidth) continue;
    const c = document.createElement("canvas");
    c.width = i.naturalWidth;
    c.height = i.naturalHeight;
    const g = c.getContext("2d");
    g.drawImage(i, 0, 0);
    const px = g.getImageData(0, 0, c.width, c.height).data;
    let opaque = 0;
    for (let k = 3; k < px.length; k += 4) opaque += px[k] === 255;
    i.dataset.opaqueShare = (opaque / (c.width * c.height)).toFixed(3);
  }
  document.body.dataset.checked = "yes";
});
</script>
"""


def test_report_renders_in_headless_chromium(config_report: Path, tmp_path: Path) -> None:
    shot = tmp_path / "shot.png"
    r = _run_chromium([f"--screenshot={shot}", f"--window-size={WINDOW[0]},{WINDOW[1]}",
                       config_report.as_uri()], tmp_path / "profile")
    assert r.returncode == 0 and shot.is_file(), r.stderr[-2000:]
    from PIL import Image

    with Image.open(shot) as im:
        assert im.format == "PNG" and im.size == WINDOW
        colours = im.convert("RGB").getcolors(maxcolors=1 << 20)
    assert colours is None or len(colours) > 200, "the screenshot is (nearly) blank"

    probe = tmp_path / "probe.html"
    probe.write_text(config_report.read_text().replace("</body>", CHECK_SCRIPT + "</body>"))
    r = _run_chromium(["--dump-dom", probe.as_uri()], tmp_path / "profile")
    assert r.returncode == 0, r.stderr[-2000:]
    dom = Page(r.stdout)
    (body,) = dom.attrs("body")
    assert body.get("data-checked") == "yes", "the probe script did not run"
    heights = {a["id"]: int(a["data-rendered-height"] or 0) for a in dom.attrs("section")}
    assert set(heights) == set(SECTIONS)
    assert all(h > 40 for h in heights.values()), heights
    widths = {a.get("alt") or a.get("id"): int(a["data-decoded-width"] or 0)
              for a in dom.attrs("img")}
    assert widths.pop("not-a-png") == 0, "a broken image must read as not decoded"
    assert len(widths) == 3 and all(w > 100 for w in widths.values()), widths
    opaque = [float(a["data-opaque-share"] or 0) for a in dom.attrs("img") if a.get("alt")]
    assert len(opaque) == 3 and min(opaque) > 0.99, f"an image did not decode whole: {opaque}"


def test_run_dir_report_shows_what_is_there_and_escapes_it(tmp_path: Path) -> None:
    summary = {"runs": [{"scenario": HOSTILE, "compensator": False, "max_abs_error_mm": 0.9,
                         f"key{HOSTILE}": f'"quoted" & {HOSTILE}'},
                        {"scenario": HOSTILE, "compensator": True, "max_abs_error_mm": 0.4}]}
    run = _run_dir(tmp_path, summary)
    out = tmp_path / "run.html"
    assert main(["report", str(run), "-o", str(out)]) == 0
    html = out.read_text()
    assert HOSTILE not in html and "<svg" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    page = Page(html)
    assert not page.attrs("script")
    assert "not-run" in page.classes["verify"] and "not-run" in page.classes["firmware"]
    for sid in ("files", "quantities", "can", "closed-loop", "verdict"):
        assert "not-run" not in page.classes[sid], sid
    assert "0.9" in page.text["closed-loop"] and "fake.png is not a PNG" in page.text[
        "verdict"]
    assert [a["alt"] for a in page.attrs("img")] == ["sim: line.png"]
    manifest = (run / "gen" / "manifest.json").read_bytes()
    assert hashlib.sha256(manifest).hexdigest() in page.text["files"]


def test_runs_of_a_config_replace_its_own_simulation(tmp_path: Path) -> None:
    summary = {"scenario": "sine-heavy-load", "compensator": True, "bus": "virtual:ehss",
               "frames_rejected": 12345}
    run = _run_dir(tmp_path, summary)
    out = tmp_path / "r.html"
    argv = ["report", str(CONFIGS["bench"]), "--runs", str(run), "--no-firmware", "-o", str(out)]
    assert main(argv) == 0
    page = Page(out.read_text())
    assert "12,345" in page.text["closed-loop"] and "virtual:ehss" in page.text["closed-loop"]
    assert "verdict-PASS" in page.classes["verify"]
    assert "not-run" in page.classes["firmware"] and "--no-firmware" in page.text["firmware"]


def test_runs_from_another_config_are_refused(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    run = _run_dir(tmp_path, {"scenario": "x", "compensator": True})
    write_files(generate(load(CONFIGS["alt"])), run / "gen")
    out = tmp_path / "r.html"
    assert main(["report", str(CONFIGS["bench"]), "--runs", str(run), "-o", str(out)]) == 2
    assert "is from another config" in capsys.readouterr().err
    assert not out.exists()


def test_empty_run_dir_says_not_run_for_every_section(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    out = tmp_path / "r.html"
    assert main(["report", str(tmp_path / "empty"), "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {out} (not run: ")
    assert all(title in said for sid, title in SECTIONS.items() if sid != "overview")
    page = Page(out.read_text())
    assert list(page.text) == list(SECTIONS)
    for sid in SECTIONS:
        if sid != "overview":
            assert "not-run" in page.classes[sid] and "not run" in page.text[sid], sid


def test_every_text_of_the_page_is_escaped() -> None:
    t = Table(HOSTILE, (HOSTILE, "b"), [(HOSTILE, HOSTILE)], note=HOSTILE)
    sec = Section("overview", HOSTILE, tables=[t], verdict="PASS", note=HOSTILE,
                  plots=[Plot(HOSTILE, "data:image/png;base64,AAAA")])
    html = render_page(Report(HOSTILE, [sec, Section("files", "x", not_run=HOSTILE)]))
    assert HOSTILE not in html
    # page title (<title>, h1), section title (nav, h2), caption, header, 2 cells, table note,
    # plot (alt, figcaption), section note, not_run: 13 places, each escaped
    assert html.count("&lt;script&gt;alert(1)&lt;/script&gt;") == 13


def test_bad_arguments_are_one_line_and_exit_2(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("name = [")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    bad_run = tmp_path / "badrun"
    bad_run.mkdir()
    (bad_run / "summary.json").write_text("{not json")
    kept = tmp_path / "kept.html"
    kept.write_text("old report")
    cases = [
        ([str(tmp_path / "nothing-here"), "-o", str(kept)], "neither a config file nor a run"),
        ([str(bad_run), "-o", str(kept)], "exists; allowed: another file, or --force"),
        ([str(bad_toml), "-o", str(kept), "--force"], "not valid TOML"),
        ([str(bad_run), "-o", str(tmp_path)], "is a folder"),
        ([str(bad_run), "-o", str(a_file / "r.html")], "cannot write there"),
        ([str(bad_run), "-o", str(kept), "--force"], "summary.json: not readable JSON"),
        ([str(bad_run), "--firmware-target", "cortex-a9"], "invalid choice"),
        ([str(bad_run), "--runs", str(bad_run), "-o", str(kept), "--force"],
         "a CONFIG to report"),
    ]
    for argv, words in cases:
        assert main(["report", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err and "Traceback" not in err, err
    assert kept.read_text() == "old report", "a failed report leaves the old file alone"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "badrun", "file.txt",
                                                          "kept.html"], "no temporary left"
