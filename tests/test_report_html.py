"""The HTML report in headless Chromium (Debian's `chromium`, installed by setup.sh): loaded from a local file,
every table has a visible box, every image decodes and every video (a rendered rollout MP4) has a frame.
Without Chromium this fails and says how to install it."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import numpy as np

import report_factory as rf
from bidexhd.report.build import ReportOptions, build_report
from bidexhd.report.document import Image, Section, Video
from bidexhd.report.html import to_html
from bidexhd.report.rollout_video import render_rollout
from bidexhd.sim.render import write_video
from bidexhd.tasks.taskset import TaskSet
from test_rollout import replay_recording
from test_train_teacher import tiny_taskset_file

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def chromium() -> str:
    found = os.environ.get("BIDEXHD_CHROMIUM") or next(filter(None, map(shutil.which, CANDIDATES)), None)
    assert found, ("headless Chromium is needed for this test and was not found on PATH: install it with "
                   "`sudo apt-get install chromium` (./setup.sh does this when run as root), or point "
                   "$BIDEXHD_CHROMIUM at a Chrome/Chromium binary")
    return found


def rendered_dom(page) -> str:
    """The DOM after the page's load handlers ran (virtual time lets them run before the dump)."""
    command = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
               "--no-first-run", "--virtual-time-budget=10000", "--dump-dom", page.resolve().as_uri()]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0 and "<body" in result.stdout, result.stderr[-2000:]
    return result.stdout


def screenshot(page, path):
    """A PNG of the page as headless Chromium draws it (kept in the test's tmp folder as an artifact)."""
    command = [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
               "--virtual-time-budget=5000", "--window-size=1200,1600", f"--screenshot={path}", page.resolve().as_uri()]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0 and path.stat().st_size > 10_000, result.stderr[-2000:]
    return path


def body_attribute(dom: str, name: str) -> int:
    match = re.search(rf'<body[^>]*\b{name}="(\d+)"', dom)
    assert match, f"the page's check script did not set {name} on <body>"
    return int(match.group(1))


def test_tables_and_images_render_in_headless_chromium(tmp_path):
    root = tmp_path / "runs"
    runs = [rf.teacher(root, "ippo-a", ("lift", "utensil", "shape"), {"train": [0.5], "test_new": [0.1]}),
            rf.student(root, "student", {("lift", "utensil", "shape"): {"train": [0.25]}})]
    files = build_report(runs, tmp_path / "report", ReportOptions(rollouts=0, show_progress=False))
    # a rollout-like GIF too, so both embedded image types are exercised
    gif = write_video(np.random.default_rng(0).integers(0, 255, (3, 24, 32, 3), dtype=np.uint8),
                      tmp_path / "report" / "media" / "clip.gif", fps=5)
    files.document.sections.append(Section("Rollouts", images=[Image(gif, "a random clip")]))

    video = render_rollout(replay_recording(), TaskSet.load(tiny_taskset_file()), tmp_path / "report" / "media" /
                           "replay.mp4", width=96, height=72, max_frames=4)
    files.document.sections[-1].videos.append(Video(video.path, video.poster, video.caption))
    files.html.write_text(to_html(files.document))

    dom = rendered_dom(files.html)
    shot = screenshot(files.html, tmp_path / "report.png")
    print(f"report screenshot: {shot}")
    images, tables = len(files.document.images), len(files.document.tables)
    # Table 1, IPPO per sub-task, the student per category at 3 ε, ε and K tables, per task, runs
    assert images == 3 and tables == 9
    assert body_attribute(dom, "data-images-decoded") == images + 1  # and the video's fallback <img>
    assert body_attribute(dom, "data-videos-total") == 1
    assert body_attribute(dom, "data-videos-ready") == 1  # this Chromium decodes H.264: the MP4 has a frame
    assert body_attribute(dom, "data-images-broken") == 0
    assert body_attribute(dom, "data-tables-visible") == tables
    assert dom.count("<table") == tables and "BiDexHD-IPPO+DAgger" in dom and "Not run (no evaluation given" in dom
    assert "paper, TACO, 141 tasks" in dom
