"""The HTML pages (report.html, galleries, a run's page, a study's): the Markdown rendered,
then opened in headless Chromium as a reader would.

The browser tests need Debian's ``chromium`` (``.ci/run`` installs it). Without it they skip,
except in CI (``CI=true``), where they fail. By hand::

    apt-get install chromium
    python -m pytest tests/outputs/test_report_html.py
    python tests/chromium.py OUT/report.html    # what one page shows, as JSON
"""

import io
import json
import os
import re
import shutil
from pathlib import Path
from urllib.parse import unquote, urlsplit

import imageio.v3 as iio
import numpy as np
import pytest
from chromium import VIEWPORT, Browser, find_chromium, inspect_page

from slfm_mujoco.cli import main
from slfm_mujoco.outputs.html import markdown_to_html, write_page
from slfm_mujoco.outputs.pages import write_run_page
from slfm_mujoco.outputs.report import GALLERY_FILE, REPORT_HTML
from slfm_mujoco.reproduce import (
    BEAM_VIDEO_FILE,
    BEAM_VIDEO_OPTIONS,
    BEAM_VIDEO_SECONDS,
    COMPARISON_OPTIONS,
    COMPARISON_SECONDS,
    COMPARISON_VIDEOS,
    REPORT_FILE,
    SUMMARY_FILE,
    VIDEO_FILE,
)
from slfm_mujoco.sim.trace import Trace

IMAGE = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")
VIDEO = re.compile(r"\[!\[[^\]]*\]\(([^)]+)\)\]\(([^)]+\.mp4)\)")
"""A video in the Markdown: its poster frame linking to the file."""


# -- the HTML is the Markdown rendered ------------------------------------------------------


def test_videos_links_and_raw_html():
    text = (
        "# A <b>title</b>\n\nsee [the gallery](figs/gallery.md#top) and "
        "[a site](https://example.org/x.md)\n\n"
        "[![the arm](arm_frame.png)](arm.mp4)\n\n[![a figure](f.png)](f.png)\n\n"
        "<script>alert(1)</script>\n\n| a | b |\n|---|---|\n| 1 \\| 2 | 3 |\n"
    )
    page = markdown_to_html(text)
    assert "<title>A &lt;b&gt;title&lt;/b&gt;</title>" in page
    assert '<video controls preload="metadata" src="arm.mp4" poster="arm_frame.png"' in page
    assert 'title="the arm"' in page and 'src="arm_frame.png"' not in page.split("<video")[0]
    assert '<a href="f.png"><img src="f.png" alt="a figure"' in page  # not a video
    assert 'href="figs/gallery.html#top"' in page
    assert 'href="https://example.org/x.md"' in page  # only the folder's own pages change
    assert "<script>" not in page and "&lt;script&gt;" in page
    assert "<td>1 | 2</td>" in page


def test_report_html_is_report_md_rendered(quick_run):
    out, code = quick_run
    assert code == 0
    pages = [out / REPORT_FILE, *out.rglob(GALLERY_FILE)]
    assert len(pages) > 5
    for md in pages:
        html = md.with_suffix(".html").read_text(encoding="utf-8")
        assert html == markdown_to_html(md.read_text(encoding="utf-8")), md
        # Self-contained: nothing named by an absolute address or path.
        assert not re.findall(r"(?:src|href|poster)=\"(?:[a-z]+:|/)", html), md
    html = (out / REPORT_HTML).read_text()
    # every video of the report is a player: the arm, the comparisons and the beam
    assert html.count("<video") == 2 + len(COMPARISON_VIDEOS)
    assert f'src="{BEAM_VIDEO_FILE}"' in html and f'src="{VIDEO_FILE}"' in html
    assert html.index("<h2>Summary</h2>") < html.index("<table>") < html.index("<h2>1.")


# -- what the browser shows -----------------------------------------------------------------


@pytest.fixture(scope="module")
def browser():
    executable = find_chromium()
    if executable is None:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail("CI=true but no chromium on PATH: .ci/run installs Debian's chromium")
        pytest.skip(
            "no chromium on PATH: apt-get install chromium, then python -m pytest "
            "tests/outputs/test_report_html.py (runs without skipping in CI)"
        )
    with Browser(executable) as b:
        yield b


def _spans(out: Path) -> dict[str, tuple[float, float]]:
    """Video file → (time span of the runs it shows [s], its frame rate [1/s]).

    From the saved traces: the arm video shows the whole table1-tuned MuJoCo run, a
    comparison video the span its runs share, at most COMPARISON_SECONDS, the beam video
    the proposed design's table1-beam run, at most BEAM_VIDEO_SECONDS.
    """
    stages = json.loads((out / SUMMARY_FILE).read_text())["stages"]
    t = Trace.load(out / "table1-tuned" / "mujoco").t
    spans = {VIDEO_FILE: (float(t[-1] - t[0]), stages["video"]["fps"])}
    for name, (folder, runs, _) in COMPARISON_VIDEOS.items():
        ts = [Trace.load(out / folder / run).t for run in runs]
        start, end = max(x[0] for x in ts), min(x[-1] for x in ts)
        spans[f"{name}.mp4"] = (
            float(min(end, start + COMPARISON_SECONDS) - start),
            COMPARISON_OPTIONS["fps"],
        )
    t = Trace.load(out / "beam-output" / "table1-beam" / "proposed_y").t
    span = float(min(t[-1], t[0] + BEAM_VIDEO_SECONDS) - t[0])
    spans[BEAM_VIDEO_FILE] = (span, BEAM_VIDEO_OPTIONS.fps)
    return spans


def page_problems(
    shown: dict, page: Path, root: Path, spans: dict[str, tuple[float, float]]
) -> list[str]:
    """What is wrong with ``page`` as ``shown`` by the browser; [] for a sound page.

    Every image of its Markdown twin is inline and loaded; every video has a player whose
    metadata loaded, with a duration within one frame of its runs' span; the page no wider
    than the screen (wide tables scroll inside it); no console error; every request and
    every relative link stays inside ``root``.
    """
    problems = []
    text = page.with_suffix(".md").read_text(encoding="utf-8")
    videos = dict((v, p) for p, v in VIDEO.findall(text))
    expected = [src for src in IMAGE.findall(text) if src not in videos.values()]
    images = [i["src"] for i in shown["images"]]
    if sorted(images) != sorted(expected):
        problems.append(
            f"images {sorted(set(images) ^ set(expected))} not both in the Markdown and the page"
        )
    problems += [
        f"image {i['src']} did not load" for i in shown["images"] if not i["naturalWidth"] > 0
    ]
    players = {v["src"]: v for v in shown["videos"]}
    if set(players) != set(videos):
        problems.append(
            f"videos {sorted(set(players) ^ set(videos))} not both in the Markdown and the page"
        )
    for src, v in players.items():
        if v["readyState"] < 1 or v["error"] is not None or v["duration"] is None:
            problems.append(f"video {src}: metadata did not load (error {v['error']})")
            continue
        if v["poster"] != videos.get(src):
            problems.append(f"video {src}: poster {v['poster']}, not {videos.get(src)}")
        span, fps = spans[Path(src).name]
        if not abs(v["duration"] - span) <= 1.0 / fps + 1e-9:
            problems.append(
                f"video {src}: {v['duration']} s, runs span {span} s "
                f"(more than one frame, {1 / fps:.3g} s)"
            )
    if shown["page_width"] > shown["viewport"][0]:
        problems.append(
            f"the page is {shown['page_width']} px wide, wider than the screen "
            f"({shown['viewport'][0]} px): a table does not scroll inside it"
        )
    problems += [f"console: {e}" for e in shown["console_errors"]]
    root = root.resolve()
    for url in shown["requests"]:
        parts = urlsplit(url)
        if parts.scheme == "data":  # inline, from the browser's own media controls
            continue
        if parts.scheme != "file" or not Path(unquote(parts.path)).is_relative_to(root):
            problems.append(f"request leaves the folder: {url[:120]}")
    for href in shown["links"]:
        parts = urlsplit(href)
        if parts.scheme or not parts.path:
            continue
        target = (page.parent / unquote(parts.path)).resolve()
        if not (target.is_relative_to(root) and target.is_file()):
            problems.append(f"link {href} points nowhere in the folder")
    return problems


def screen_problems(shown: dict) -> list[str]:
    """The first screen by structure: not blank, the summary table on it, with text."""
    shot = iio.imread(io.BytesIO(shown["screenshot"]))[..., :3].astype(float)
    width, height = VIEWPORT
    problems = []
    if shot.shape[:2] != (height, width):
        problems.append(f"screenshot is {shot.shape[1]}x{shot.shape[0]}, not {width}x{height}")
    grey = shot.mean(axis=2)
    if grey.std() < 10 or (grey < 128).mean() < 0.01:
        problems.append("the first screen is blank")
    box = shown["first_table"]
    if box is None or box["heading"].strip() != "Summary":
        return [*problems, f"the first table follows {box and box['heading']!r}, not Summary"]
    if not (0 <= box["top"] and box["top"] + box["height"] <= height and box["width"] > 0):
        problems.append(f"the summary table is not whole on the first screen: {box}")
    top, left = int(box["top"]), int(box["left"])
    inside = grey[top : top + int(box["height"]), left : left + int(box["width"])]
    if inside.size == 0 or not 0.01 < (inside < 128).mean() < 0.5:
        problems.append("the summary table's box shows no text")
    return problems


def test_the_report_in_a_browser(quick_run, browser):
    out, _ = quick_run
    shown = inspect_page(browser, out / REPORT_HTML)
    assert page_problems(shown, out / REPORT_HTML, out, _spans(out)) == []
    assert len(shown["videos"]) == 2 + len(COMPARISON_VIDEOS)  # the arm, comparisons, beam
    assert len(shown["images"]) >= 8  # the figures inline, beside the videos' posters
    assert screen_problems(shown) == []
    assert shown["marks"] and all(m["width"] >= 8 for m in shown["marks"]), shown["marks"]


def test_a_verdict_mark_is_drawn_without_an_emoji_font(browser, tmp_path):
    """✓ and ✗ are inline SVG in the page: each has a box of about one em (16 px)."""
    from slfm_mujoco.outputs.html import FAIL_MARK, PASS_MARK

    lines = ["# Marks", "", "| claim | verdict |", "|---|---|"]
    lines += [f"| a | {PASS_MARK} holds |", f"| b | {FAIL_MARK} does not hold |"]
    shown = inspect_page(browser, write_page(tmp_path / "marks.md", lines)[1])
    assert [m["label"] for m in shown["marks"]] == ["holds", "fails"]
    assert all(12 <= m["width"] <= 24 and 12 <= m["height"] <= 24 for m in shown["marks"])


@pytest.mark.slow
def test_every_gallery_in_a_browser(quick_run, browser):
    """About 10 pages of 10-40 figures each: 8-12 s on two cores, so not by default."""
    out, _ = quick_run
    pages = sorted(p.with_suffix(".html") for p in out.rglob(GALLERY_FILE))
    assert len(pages) > 5
    for page in pages:
        shown = inspect_page(browser, page)
        assert page_problems(shown, page, out, {}) == [], page
        assert len(shown["images"]) > 1


def test_a_wide_table_scrolls_inside_the_page(browser, tmp_path):
    columns = [f"column {k} [unit]" for k in range(40)]
    lines = [
        "# Wide",
        "",
        "| " + " | ".join(columns) + " |",
        "|" + "---|" * 40,
        "| " + " | ".join("0.012345" for _ in columns) + " |",
    ]
    page = write_page(tmp_path / "wide.md", lines)[1]
    shown = inspect_page(browser, page)
    assert page_problems(shown, page, tmp_path, {}) == []
    assert shown["first_table"]["width"] <= VIEWPORT[0]


def _copy(out: Path, to: Path) -> Path:
    """A copy of the report's folder made of hard links (cheap; deleting one is local)."""
    shutil.copytree(out, to, copy_function=os.link)
    return to


def test_the_browser_check_fails_without_an_image_or_a_video(quick_run, browser, tmp_path):
    out = _copy(quick_run[0], tmp_path / "copy")
    figure = IMAGE.findall((out / REPORT_FILE).read_text())[0]
    (out / figure).unlink()
    (out / VIDEO_FILE).unlink()
    shown = inspect_page(browser, out / REPORT_HTML)
    problems = page_problems(shown, out / REPORT_HTML, out, _spans(out))
    assert f"image {figure} did not load" in problems
    assert any(p.startswith(f"video {VIDEO_FILE}: metadata did not load") for p in problems)
    assert sum("ERR_FILE_NOT_FOUND" in p for p in problems) >= 2
    assert any(p.startswith(f"link {figure} points nowhere") or figure in p for p in problems)


# -- a run's page and a study's -------------------------------------------------------------


def test_plot_html_page_plays_the_runs_video(quick_run, browser, tmp_path, capsys):
    from slfm_mujoco.outputs.video import render_video

    run = tmp_path / "lqr"  # a run with few figures: the cheapest to plot
    run.mkdir()
    for name in ("trace.npz", "metrics.json"):
        shutil.copy(quick_run[0] / "table2-tuned" / "mujoco" / "lqr" / name, run / name)
    trace = Trace.load(run)
    fps = 10.0  # as slfm render RUN --out RUN/arm.mp4, small
    render_video(trace, run / "arm.mp4", width=160, height=120, fps=fps, samples=0, camera="top")
    assert main(["plot", str(run), "--html", "--dpi", "40"]) == 0
    assert str(run / "report.html") in capsys.readouterr().out
    shown = inspect_page(browser, run / "report.html")
    span = float(trace.t[-1] - trace.t[0])
    assert page_problems(shown, run / "report.html", run, {"arm.mp4": (span, fps)}) == []
    assert len(shown["images"]) == len(list((run / "figures").glob("*.png"))) > 3
    assert shown["videos"][0]["poster"] == "arm_frame.png" and (run / "arm_frame.png").is_file()
    assert "| lqr | table2-tuned | mujoco | lqr | ok |" in (run / "report.md").read_text()


def test_a_run_without_figures_gives_a_page_that_says_so(quick_run, browser, tmp_path):
    run = tmp_path / "bare"
    run.mkdir()
    shutil.copy(quick_run[0] / "table1-printed" / "fractional" / "trace.npz", run)
    page = write_run_page(run, [])
    assert (
        "**No figures** in `bare`: `slfm plot bare` draws them." in (run / "report.md").read_text()
    )
    shown = inspect_page(browser, page)
    assert page_problems(shown, page, run, {}) == []
    assert shown["images"] == [] and "No figures in bare" in shown["text"]
    assert "barrier_breach" in shown["text"]  # the run's status, from its trace


def test_the_study_page(browser, tmp_path):
    out = tmp_path / "mc"
    assert (
        main(
            [
                "montecarlo",
                "--samples",
                "2",
                "--set",
                "simulation.t_end=0.1",
                "--plant",
                "integer",
                "--grid",
                "plant.b_eq=0.5:0.7:2",
                "--grid",
                "plant.j_l=0.03:0.032:2",
                "--workers",
                "1",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    shown = inspect_page(browser, out / "report.html")
    assert page_problems(shown, out / "report.html", out, {}) == []
    assert sorted(Path(i["src"]).name for i in shown["images"]) == [
        "histograms.png",
        "metric_vs_key.png",
        "success_map.png",
    ]
    assert f"{summary['p_constraints_held']:.3f} (Wilson 95 %" in shown["text"]
    assert "plant.b_eq\tgrid 0.5:0.7:2" in shown["text"]
    # ... and without its figures, a page that says so.
    shutil.rmtree(out / "figures")
    from slfm_mujoco.outputs.pages import write_study_page

    shown = inspect_page(browser, write_study_page(out))
    assert page_problems(shown, out / "report.html", out, {}) == []
    assert shown["images"] == [] and "No figures in figures/" in shown["text"]


def test_screenshot_helper_sees_a_blank_screen():
    """screen_problems can fail: a white screen and a missing table are reported."""
    width, height = VIEWPORT
    buf = io.BytesIO()
    iio.imwrite(buf, np.full((height, width, 3), 255, np.uint8), extension=".png")
    problems = screen_problems({"screenshot": buf.getvalue(), "first_table": None})
    assert problems[0] == "the first screen is blank" and "not Summary" in problems[1]
