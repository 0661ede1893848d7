"""The meshcat viewer: self-contained page, rendering in headless Chromium, live server on 127.0.0.1."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from netcheck import listening as _listening

from humanpred import predictors, viewer
from humanpred.data.sources import open_dataset
from humanpred.evaluation.runner import standard_split
from humanpred.viewer.scene import PREDICTION_COLORS, TRUTH_COLOR, OfflineWindow

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
                  "--no-first-run", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--window-size=800,600", "--virtual-time-budget=5000"]


@pytest.fixture(scope="module")
def reaches() -> dict[str, tuple]:
    """A few synthetic reaches per representation, split, with two analytic predictors fitted."""
    out = {}
    for rep in ("joint_angles", "arm"):
        data = open_dataset("synthetic-reaches", rep, n_trajectories=10)
        train, test, _ = standard_split(data)
        fitted = {m: predictors.get(m, representation=rep, history=10).fit(train.trajectories)
                  for m in ("vel_pred", "lin_pred")}
        out[rep] = (test, fitted)
    return out


def _scene(reaches: dict, rep: str, **kw) -> viewer.ViewerScene:
    test, fitted = reaches[rep]
    return viewer.scene_from_predictors(test, fitted, trajectory=0, horizon=30, **kw)


def _nodes(window: OfflineWindow) -> set[str]:
    """Paths of the scene tree's nodes that hold an object."""
    found: set[str] = set()

    def rec(node, prefix: str) -> None:
        for name, child in list(node.items()):
            path = f"{prefix}/{name}"
            if child.object is not None:
                found.add(path)
            rec(child, path)

    rec(window.tree, "")
    return found


def _colors(window: OfflineWindow, prefix: str) -> set[int]:
    """Material colours (0xRRGGBB) of the scene tree's objects whose path starts with ``prefix``."""
    import umsgpack

    found: set[int] = set()

    def rec(node, path: str) -> None:
        for name, child in list(node.items()):
            sub = f"{path}/{name}"
            if child.object is not None and sub.startswith(prefix):
                found.update(m["color"] for m in umsgpack.unpackb(child.object)["object"].get("materials", []))
            rec(child, sub)

    rec(window.tree, "")
    return found


def test_page_is_self_contained_and_written_atomically(reaches, tmp_path):
    page = viewer.write_html(_scene(reaches, "joint_angles"), tmp_path / "sub" / "page.html")
    text = page.read_text(encoding="utf-8")
    assert [p.name for p in page.parent.iterdir()] == ["page.html"]  # no temporary file left
    # no external resources: no src/href pointing anywhere, no script loaded from a file
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|//|ws:)""", text, re.I)
    assert "<script src" not in text.replace(" ", "").lower()
    assert "<link" not in text.lower()
    assert "viewer.connect" not in text  # no websocket to a server
    for name in ("ground truth", "vel_pred", "lin_pred", "target"):
        assert name in text  # legend


def test_scene_holds_instances_paths_target_robot_and_animation(reaches):
    scene = _scene(reaches, "joint_angles")
    vis = viewer.offline_visualizer()
    viewer.draw_scene(vis, scene)
    nodes = _nodes(vis.window)
    for prefix in ("/meshcat/humanpred/truth/", "/meshcat/humanpred/pred/vel_pred/",
                   "/meshcat/humanpred/pred/lin_pred/", "/meshcat/humanpred/workspace/robot/"):
        assert sum(n.startswith(prefix) for n in nodes) >= 5, prefix
    for j in ("wrist", "elbow", "shoulder"):
        assert f"/meshcat/humanpred/paths/vel_pred/{j}/line" in nodes
        assert f"/meshcat/humanpred/paths/past/{j}/line" in nodes
    assert "/meshcat/humanpred/target" in nodes and "/meshcat/humanpred/floor" in nodes
    assert vis.window.tree.animation is not None  # set_animation lands on the root


def test_uncertainty_spheres_and_samples_and_stick_robot(reaches):
    test, _ = reaches["arm"]
    traj = test.trajectories[0]
    past, truth = traj[20:30], traj[30:50]
    rng = np.random.default_rng(0)
    samples = truth[None] + 0.01 * rng.standard_normal((4, *truth.shape))
    track = viewer.PredictionTrack("gp", truth + 0.02, wrist_std=np.linspace(0.0, 0.05, 20), samples=samples)
    scene = viewer.ViewerScene("arm", test.fps, past, truth, [track], target=truth[-1, 6:9], robot="stick")
    vis = viewer.offline_visualizer()
    viewer.draw_scene(vis, scene, animate=False)
    nodes = _nodes(vis.window)
    assert sum("/uncertainty/gp/std" in n for n in nodes) == 10
    assert sum(re.search(r"/uncertainty/gp/sample\d/line$", n) is not None for n in nodes) == 4
    assert "/meshcat/humanpred/workspace/robot/link0" in nodes
    assert "/meshcat/humanpred/truth/shoulder-elbow" in nodes  # stick skeleton
    assert track.color == PREDICTION_COLORS[0]


def test_bad_scene_inputs_say_what_to_do():
    from humanpred.errors import InputError

    with pytest.raises(InputError, match="wrist, arm or joint_angles"):
        viewer.ViewerScene("state", 120.0, np.zeros((10, 1)), None)
    with pytest.raises(InputError, match="expected"):
        viewer.ViewerScene("wrist", 120.0, np.zeros((10, 3)), np.zeros((5, 2)))


# ---- headless Chromium ----------------------------------------------------------------------------
def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        msg = "chromium not found (apt-get install -y chromium)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return exe


def _screenshot(html: Path, tmp_path: Path) -> np.ndarray:
    import matplotlib.image as mimage

    tmp_path.mkdir(parents=True, exist_ok=True)
    png = tmp_path / "shot.png"
    cmd = [_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}",
           html.resolve().as_uri()]
    res = subprocess.run(cmd, capture_output=True, timeout=120, cwd=tmp_path)
    assert png.is_file(), res.stderr.decode(errors="replace")[-2000:]
    return mimage.imread(str(png))[..., :3]


def _hue_pixels(img: np.ndarray, color: int, min_saturation: float = 0.4) -> int:
    import matplotlib.colors as mcolors

    rgb = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255]) / 255.0
    hue = mcolors.rgb_to_hsv(rgb)[0]
    hsv = mcolors.rgb_to_hsv(img)
    dh = np.abs((hsv[..., 0] - hue + 0.5) % 1.0 - 0.5)
    return int(((dh < 0.03) & (hsv[..., 1] > min_saturation)).sum())


def _grey_pixels(img: np.ndarray) -> int:
    spread = img.max(-1) - img.min(-1)
    v = img.max(-1)
    return int(((spread <= 6 / 255) & (v > 60 / 255) & (v < 200 / 255)).sum())


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.parametrize("rep", ["joint_angles", "arm"])
def test_static_page_renders_human_and_predictions_in_chromium(reaches, tmp_path, rep):
    _chromium()
    scene = _scene(reaches, rep)
    # no legend: its colour swatches must not be what the pixel checks find
    page = tmp_path / "page.html"
    page.write_text(viewer.scene_html(scene, legend=False), encoding="utf-8")
    # under CPU load headless Chromium can capture before every mesh is drawn (a few hundred grey pixels
    # instead of thousands): up to three fresh captures, same checks
    for attempt in range(3):
        img = _screenshot(page, tmp_path / f"capture{attempt}")
        if (_grey_pixels(img) > 500 and _hue_pixels(img, PREDICTION_COLORS[0]) > 100
                and _hue_pixels(img, PREDICTION_COLORS[1]) > 50):
            break
    assert img.shape[:2] == (600, 800)
    assert img.std() > 0.05 and len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 200
    assert _grey_pixels(img) > 500, "no ground-truth grey in the screenshot"
    assert scene.predictions[0].color == PREDICTION_COLORS[0]
    assert _hue_pixels(img, PREDICTION_COLORS[0]) > 100, "no pixels of the first prediction's colour"
    assert _hue_pixels(img, PREDICTION_COLORS[1]) > 50, "no pixels of the second prediction's colour"
    # the grey found is the ground truth's: every truth node is drawn in TRUTH_COLOR, a grey the check accepts
    vis = viewer.offline_visualizer()
    viewer.draw_scene(vis, scene)
    assert _colors(vis.window, "/meshcat/humanpred/truth/") == {TRUTH_COLOR}
    assert _grey_pixels(np.array([[[(TRUTH_COLOR >> 16 & 255) / 255] * 3]])) == 1


# ---- live server --------------------------------------------------------------------------------



@pytest.mark.slow
def test_live_server_listens_on_localhost_only_and_stops_on_ctrl_c(tmp_path):
    if not Path("/proc/net/tcp").exists():
        pytest.skip("needs Linux /proc")
    cmd = [sys.executable, "-m", "humanpred.cli", "view", "--serve", "--representation", "wrist", "--methods",
           "vel_pred", "--samples", "0", "--robot", "stick"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    server_pid = None
    try:
        deadline = time.monotonic() + 120
        line = ""
        while "meshcat viewer at" not in line:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no URL printed"
        url = re.search(r"(http://\S+)", line).group(1)
        server_pid = int(re.search(r"server pid (\d+)", line).group(1))
        assert url.startswith("http://127.0.0.1:")
        socks = _listening(server_pid)
        assert len(socks) >= 2, socks  # the web server and the zmq socket
        assert all(addr == "127.0.0.1" for addr, _ in socks), socks
        assert int(url.split(":")[2].split("/")[0]) in {p for _, p in socks}
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert resp.status == 200 and b"MeshCat" in resp.read()
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0
        assert "stopped" in rest
        assert not Path(f"/proc/{server_pid}").exists(), "the meshcat server process is still there"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if server_pid is not None and Path(f"/proc/{server_pid}").exists():
            os.kill(server_pid, signal.SIGKILL)


# ---- CLI ----------------------------------------------------------------------------------------
def test_cli_view_html_and_help(tmp_path, capsys):
    from humanpred.cli import main as cli_main

    out = tmp_path / "view.html"
    rc = cli_main(["view", "--html", str(out), "--representation", "arm", "--methods", "vel_pred,lin_pred",
                        "--samples", "0", "--robot", "none", "--horizon", "20"])
    assert rc == 0 and out.is_file() and "vel_pred" in out.read_text(encoding="utf-8")
    assert cli_main(["view", "--html", str(out), "--methods", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_main(["view", "--help"])
    assert "example" in capsys.readouterr().out


def test_cli_view_saved_prediction_finds_its_ground_truth(tmp_path, capsys):
    from humanpred._io import atomic_savez
    from humanpred.cli import main as cli_main

    data = open_dataset("synthetic-reaches", "wrist")
    traj = data.trajectories[3]
    past, future = traj[40:50], traj[50:80]
    npz = tmp_path / "pred.npz"
    header = {"format": "humanpred.prediction", "format_version": 1, "method": "gp_multistep",
              "representation": "wrist", "fps": data.fps, "horizon": 30}
    atomic_savez(npz, {"states": future + 0.01, "past": past, "gp_var": np.linspace(0.01, 0.2, 30),
                       "header": np.array(json.dumps(header))})
    out = tmp_path / "pred.html"
    assert cli_main(["view", "--html", str(out), "--prediction", str(npz), "--robot", "none"]) == 0
    err = capsys.readouterr().err
    assert f"{data.names[3]} frames 40-80" in err
    assert "gp_multistep" in out.read_text(encoding="utf-8")
