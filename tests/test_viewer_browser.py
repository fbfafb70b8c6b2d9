"""`bidexhd view` in headless Chromium: the viser scene has the hands, objects and keypoints, the page draws it,
and the timeline moves the objects. BIDEXHD_WRITE_SCREENSHOT=1 also writes docs/viewer.png (the README's)."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from bidexhd.cli.main import main
from bidexhd.viewer.app import start_viewer
from bidexhd.viewer.ports import free_port
from test_report_html import chromium
from test_rollout import replay_recording
from test_train_teacher import tiny_taskset_file

DOCS_SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "viewer.png"


@pytest.fixture
def viewer():
    recording = replay_recording()
    started = start_viewer(tiny_taskset_file(), recording.manifest["task_id"], recording=recording,
                           port=free_port())
    yield started
    started.stop()
    with socket.socket() as probe:  # stopped: nothing listens there any more (closed connections may linger)
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind(("127.0.0.1", started.server.get_port()))


def screenshot(url: str, path: Path) -> np.ndarray:
    command = [chromium(), "--headless", "--no-sandbox", "--disable-dev-shm-usage", "--no-first-run",
               "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--window-size=960,640",
               "--virtual-time-budget=4000", f"--screenshot={path}", url]
    # software WebGL is slow on a loaded 2-core machine: 30 s there when idle, over 90 s when oversubscribed
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0 and path.exists(), result.stderr[-2000:]
    return np.asarray(Image.open(path).convert("RGB"))


def test_viewer_scene_in_headless_chromium(viewer, tmp_path):
    scene = viewer.server.scene
    for name in ("/table", "/hands/lh_palm", "/hands/rh_palm", "/demonstration/keypoints",
                 "/demonstration/object_paths", "/grasp/centres", "/grasp/x0_tool", "/grasp/x0_object",
                 "/rollout/reference"):
        assert scene.get_handle_by_name(name) is not None, name
    objects = [viewer.scene.model.body(viewer.scene.sides[s].object_body_id).name for s in ("left", "right")]
    tool = scene.get_handle_by_name(f"/objects/{objects[1]}")
    assert tool is not None and scene.get_handle_by_name(f"/objects/{objects[0]}") is not None
    assert len(viewer.keypoints.points) == 10  # two wrists and eight fingertips

    image = screenshot(viewer.url, tmp_path / "viewer.png")
    print(f"viewer screenshot: {tmp_path / 'viewer.png'}")
    scene_part = image[:, : int(image.shape[1] * 0.6)].astype(float)  # left of the GUI panel: the 3D view
    assert scene_part.var() > 200, "the 3D view is blank"
    if os.environ.get("BIDEXHD_WRITE_SCREENSHOT") == "1":
        DOCS_SCREENSHOT.parent.mkdir(exist_ok=True)
        shutil.copy(tmp_path / "viewer.png", DOCS_SCREENSHOT)

    start = np.array(tool.position)
    viewer.slider.value = viewer.timeline.steps - 1  # the slider's callback poses the scene
    assert viewer.step == viewer.timeline.steps - 1
    assert np.linalg.norm(np.array(tool.position) - start) > 0.01
    assert "stage 2" in viewer.readout.content and "r_total" in viewer.readout.content


def test_bad_input_is_one_line(tmp_path, capsys):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["view", "--taskset", str(tiny_taskset_file()), "--task", "x", "--port", str(port)]) == 2
        error = capsys.readouterr().err.strip()
        assert f"port {port} on 127.0.0.1 is in use" in error and "try --port " in error and "\n" not in error
    assert main(["view", "--taskset", str(tiny_taskset_file()), "--task", "nope", "--port", str(free_port())]) == 2
    assert f"no task 'nope' in task set {tiny_taskset_file()}" in capsys.readouterr().err
