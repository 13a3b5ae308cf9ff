"""The first look at a recording: Rerun's web viewer, screenshotted with headless Chromium.

The blueprint's 3D view must frame the whole cell (table, product, arm, hand and its safety sphere) with the
separation plot and the decision log beside it -- not start with the camera inside the arm.
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.core.orchestrator import Twin, TwinConfig
from twin.core.scenario import load

sys.path.insert(0, str(Path(__file__).parent))
from webshot import chromium, screenshot  # noqa: E402

RERUN = Path(sys.executable).parent / "rerun"
SHOT = Path(os.environ.get("HRC_TWIN_RERUN_SHOT", "")) if os.environ.get("HRC_TWIN_RERUN_SHOT") else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _plot_pixels(img: np.ndarray) -> int:
    """Coloured pixels in the separation plot (top right): its lines, once the samples are there."""
    plot = img[70:420, int(img.shape[1] * 0.62):]
    return int(((plot.max(axis=2) - plot.min(axis=2)) > 60).sum())


def _drawn(png: bytes) -> bool:
    img = _pixels(png)
    return _table_share(img) > 0.05 and _plot_pixels(img) > 300


def _table_share(img: np.ndarray) -> float:
    """Share of the 3D view (the left 60 % of the page) in the table's wood brown (twin.core.cell.scene.RGBA_TABLE)."""
    view = img[60:, : int(img.shape[1] * 0.6)]
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    brown = (r > g + 12) & (g > b + 10) & (r - b > 40) & (r > 60) & (r < 220)
    return float(brown.mean())


@pytest.mark.skipif(chromium() is None, reason="Debian's chromium is not installed; CI installs it (.ci/run)")
def test_web_viewer_opens_on_the_whole_cell(tmp_path) -> None:
    out = tmp_path / "run"
    Twin(load("toybox"), TwinConfig(planner="greedy-v1", max_sim_time=3.0), out_dir=out, run_id="toybox-view").run()
    web, grpc = _free_port(), _free_port()
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "xdg")}
    subprocess.run([str(RERUN), "analytics", "disable"], env=env, capture_output=True, timeout=60)
    viewer = subprocess.Popen([str(RERUN), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
                               "--port", str(grpc), str(out / "run.rrd")], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        png = screenshot(url, tmp_path / "rerun.png", tmp_path / "profile", wait_s=240,
                         ready=_drawn)
    finally:
        os.killpg(viewer.pid, 15)
        viewer.wait(20)
    if SHOT is not None:
        shutil.copy(png, SHOT)
    img = _pixels(png.read_bytes())
    assert img.shape[0] >= 800 and img.std() > 20, "blank screenshot"
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 500, "a flat page, not a rendered viewer"
    # the table fills a good part of the 3D view: the camera stands outside the cell, not inside the arm
    assert _table_share(img) > 0.05, f"table share {_table_share(img):.3f}"
    # the separation plot beside it has its lines
    assert _plot_pixels(img) > 300, f"{_plot_pixels(img)} coloured pixels in the plot"
