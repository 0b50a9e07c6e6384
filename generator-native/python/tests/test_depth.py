"""A depth map makes a track metric from Python as `proxypose track --depth`
does: the same bytes, the map's intrinsics as the camera where none is
given, and the same refusals."""

import json

import numpy as np
import pytest

import proxypose
from conftest import QUERY

SCALE = 2.0


def write_maps(path, gt_path, intrinsics=None):
    """Maps of a plane through the true cube centre facing the camera, at
    SCALE metres per scene unit and half the video's resolution."""
    gt = json.loads(gt_path.read_text())
    w, h = gt["intrinsics"]["width"] // 2, gt["intrinsics"]["height"] // 2
    depth = np.stack([np.full((h, w), SCALE * f["t"][2], np.float32) for f in gt["frames"]])
    arrays = {"depth": depth}
    if intrinsics is not None:
        arrays["intrinsics"] = np.repeat(np.asarray(intrinsics, np.float32)[None], len(depth), axis=0)
    np.savez(path, **arrays)
    return path


def cli_files(cli, video, tmp_path, *options):
    out, csv, tum = (tmp_path / f"cli.{e}" for e in ("json", "csv", "tum"))
    cli.run("track", video, "--query", "140,150", "--out", out, "--csv", csv, "--tum", tum, *options)
    return out.read_text(), csv.read_text(), tum.read_text()


def test_a_depth_map_gives_the_clis_metric_track(cli, proxy, tmp_path):
    video, gt = proxy
    maps = write_maps(tmp_path / "d.npz", gt)
    want = cli_files(cli, video, tmp_path, "--depth", maps)
    t = proxypose.track(video, query=QUERY, depth=maps)
    assert (t.to_json(), t.to_csv(), t.to_tum()) == want
    doc = json.loads(t.to_json())
    assert doc["units"] == "m" and abs(doc["depth"]["scale_m"] - SCALE) < 0.02 * SCALE
    # t is in metres: frame 1's depth is the map's.
    assert abs(t.t[0, 2] - SCALE * json.loads(gt.read_text())["frames"][0]["t"][2]) < 0.02 * SCALE


def test_the_maps_intrinsics_are_the_camera_unless_one_is_given(cli, proxy, tmp_path):
    video, gt = proxy
    # Map pixels are half the video's: 150 px of focal length is 300 px.
    k = [[150.0, 0.0, 64.5], [0.0, 150.0, 63.5], [0.0, 0.0, 1.0]]
    maps = write_maps(tmp_path / "k.npz", gt, k)
    want = cli_files(cli, video, tmp_path, "--da3", maps)
    t = proxypose.track(video, query=QUERY, da3=maps)
    assert (t.to_json(), t.to_csv(), t.to_tum()) == want
    assert t.intrinsics["fx"] == 300.0 and t.intrinsics["cx"] == 129.0
    # A field of view given wins over the map's camera, as --fov-deg does.
    want = cli_files(cli, video, tmp_path, "--depth", maps, "--fov-deg", "45")
    t = proxypose.track(video, query=QUERY, fov_deg=45, depth=maps)
    assert t.to_json() == want[0] and t.intrinsics["fx"] != 300.0


def test_metric_tracks_are_not_resmoothed_or_bundled_and_bad_maps_are_refused(cli, proxy, tmp_path):
    video, gt = proxy
    maps = write_maps(tmp_path / "d.npz", gt)
    metric = proxypose.track(video, query=QUERY, depth=maps)
    with pytest.raises(ValueError, match="made with a depth map"):
        metric.resmooth(w_at=1e5)
    unitless = proxypose.track(video, query=QUERY)
    with pytest.raises(ValueError, match="track 1: a track in \"m\""):
        proxypose.bundle([unitless, metric])
    # Frames in an array, or pushed one by one, with the map: the path's track.
    frames = np.stack(list(proxypose.read_frames(video)))
    assert proxypose.track(frames, query=QUERY, depth=maps).to_json() == metric.to_json()
    t = proxypose.Tracker(query=QUERY, depth=maps)
    for f in frames:
        t.push(f)
    assert t.finish().to_json() == metric.to_json()
    with pytest.raises(ValueError, match="depth or da3, not both"):
        proxypose.track(video, query=QUERY, depth=maps, da3=maps)
    # The command line's messages: another frame count, no intrinsics for --da3.
    short = tmp_path / "short.npz"
    np.savez(short, depth=np.load(maps)["depth"][:5])
    with pytest.raises(ValueError, match=r"short\.npz: .*frames") as e:
        proxypose.track(video, query=QUERY, depth=short)
    assert str(e.value) == cli.error("track", video, "--query", "140,150", "--depth", short, "--out", tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(ValueError, match="no \"intrinsics\" array"):
        proxypose.track(video, query=QUERY, da3=maps)
