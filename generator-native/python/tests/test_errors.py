"""Every error is a Python exception with the command line's message, never a
crash of the interpreter."""

import json

import numpy as np
import pytest

import proxypose
from conftest import QUERY


def test_a_missing_video_is_file_not_found_with_the_clis_message(cli, tmp_path):
    missing = tmp_path / "missing.mp4"
    want = cli.error("track", missing, "--out", tmp_path / "t.json")
    with pytest.raises(FileNotFoundError) as e:
        proxypose.track(missing)
    assert str(e.value) == want
    with pytest.raises(FileNotFoundError):
        proxypose.read_frames(missing)


def test_a_file_that_is_not_a_video_is_a_value_error(cli, tmp_path):
    bad = tmp_path / "notes.mp4"
    bad.write_text("not a video\n")
    want = cli.error("track", bad, "--out", tmp_path / "t.json")
    with pytest.raises(ValueError) as e:
        proxypose.track(bad)
    assert str(e.value) == want


def test_bad_settings_are_value_errors_with_the_clis_message(cli, proxy, tmp_path):
    video, _ = proxy
    out = tmp_path / "t.json"
    cases = [
        (dict(fov_deg=200), ["--fov-deg", "200"]),
        (dict(query=(999, 5)), ["--query", "999,5"]),
        (dict(w_at=-1.0), ["--w-at", "-1.0"]),
        (dict(smooth_loss="quadratic"), ["--smooth-loss", "quadratic"]),
        (dict(edge_window=0), ["--edge-window", "0"]),
    ]
    for kwargs, args in cases:
        want = cli.error("track", video, "--out", out, *args)
        with pytest.raises(ValueError) as e:
            proxypose.track(video, **kwargs)
        assert str(e.value) == want, kwargs


def test_a_first_frame_without_a_cube_is_refused(cli, tmp_path):
    black = np.zeros((4, 64, 64, 3), np.uint8)
    with pytest.raises(ValueError, match=r"^no cube face found in frame 1 \(is this a proxy video\?\)$"):
        proxypose.track(black)
    tracker = proxypose.Tracker()
    with pytest.raises(ValueError, match="no cube face found in frame 1"):
        tracker.push(black[0])
    with pytest.raises(ValueError, match="frame 1"):
        tracker.push(black[0])


def test_unknown_options_and_wrong_frames_are_type_or_value_errors(proxy):
    video, _ = proxy
    with pytest.raises(TypeError, match="--no-such-option"):
        proxypose.track(video, no_such_option=3)
    with pytest.raises(TypeError, match="output"):
        proxypose.track(video, csv="x.csv")
    with pytest.raises(TypeError, match="uint8"):
        proxypose.track(np.zeros((2, 32, 32, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(N, H, W, 3\)"):
        proxypose.track(np.zeros((32, 32, 3), np.uint8))
    with pytest.raises(ValueError, match="shape"):
        proxypose.track([np.zeros((32, 32), np.uint8)])
    with pytest.raises(TypeError, match="source must be"):
        proxypose.track(42)
    frames = np.stack(list(proxypose.read_frames(video)))
    tracker = proxypose.Tracker(query=QUERY)
    tracker.push(frames[0])
    with pytest.raises(ValueError, match="64x64"):
        tracker.push(np.zeros((64, 64, 3), np.uint8))
    with pytest.raises(ValueError, match="no frames"):
        proxypose.Tracker().finish()
    with pytest.raises(ValueError, match="not both"):
        proxypose.track(video, fov_deg=50, focal_px=300)


def test_bad_track_files_give_the_clis_messages(cli, tmp_path):
    missing = tmp_path / "missing.json"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something/else"}))
    for path, exc in [(missing, FileNotFoundError), (bad, ValueError)]:
        want = cli.error("render", "--track", path, "--out", tmp_path / "o.mp4")
        with pytest.raises(exc) as e:
            proxypose.read_track(path)
        assert str(e.value) == want


def test_evaluate_errors(cli, proxy, tmp_path):
    video, gt = proxy
    t = proxypose.track(video, query=QUERY)
    with pytest.raises(FileNotFoundError):
        proxypose.evaluate(t, tmp_path / "missing.json")
    g = json.loads(gt.read_text())
    g["frames"] = g["frames"][:5]
    with pytest.raises(ValueError, match="the track has 24 frames but the ground truth has 5"):
        proxypose.evaluate(t, g)
    with pytest.raises(ValueError, match="not a ground-truth file"):
        proxypose.evaluate(t, {"frames": []})


def test_render_and_camera_errors():
    with pytest.raises(ValueError, match="rotation"):
        proxypose.render(np.zeros((1, 3, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"\(N, 3, 3\)"):
        proxypose.render(np.eye(3)[None], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="aa must be"):
        proxypose.render(np.eye(3), np.array([0, 0, 1.0]), aa="ss3")
    with pytest.raises(ValueError, match="--fov-deg 200"):
        proxypose.camera(fov_deg=200)
    with pytest.raises(ValueError, match="outside the 512x512 image"):
        proxypose.canonical_pose((600, 10))
