"""Bundle adjustment, metrics, rendering, the canonical pose, evo and the
documentation: the command line's results from the solver's functions."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import proxypose
from conftest import QUERY, SIZE, have_evo


def test_evaluate_gives_the_clis_numbers(cli, proxy, tmp_path):
    video, gt = proxy
    t = proxypose.track(video, query=QUERY)
    p = tmp_path / "t.json"
    t.to_json(p)
    want = json.loads(cli.run("eval", "--pred", p, "--gt", gt, "--json").stdout)
    got = proxypose.evaluate(t, gt)
    assert got == want
    assert proxypose.evaluate(p, json.loads(gt.read_text())) == want
    assert got["are_deg"] < 1.0 and got["frames"] == 24
    assert set(["ate", "are_deg", "rpe_t", "rpe_r_deg", "dist_2d_px"]) <= set(got)
    want5 = json.loads(cli.run("eval", "--pred", p, "--gt", gt, "--json", "--rot-threshold-deg", "0.1").stdout)
    assert proxypose.evaluate(t, gt, rot_threshold_deg=0.1) == want5


def test_evaluate_warns_about_another_camera(proxy):
    video, gt = proxy
    t = proxypose.track(video, query=QUERY, fov_deg=50)
    with pytest.warns(UserWarning, match="not that of the ground truth"):
        proxypose.evaluate(t, gt)


def test_bundle_gives_the_clis_tracks(cli, proxy, tmp_path):
    video, _ = proxy
    a = proxypose.track(video, query=QUERY)
    b = proxypose.track(video, query=QUERY, w_at=5e4)
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    a.to_json(pa)
    b.to_json(pb)
    out = tmp_path / "bundled"
    cli.run("bundle", pa, pb, "--out", out, "--w-ar", "100")
    got = proxypose.bundle([a, b], w_ar=100.0)
    assert [g.to_json() for g in got] == [(out / "a.json").read_text(), (out / "b.json").read_text()]
    assert got[0].bundle is not None and got[0].settings is None
    with pytest.raises(TypeError):
        proxypose.bundle([a, "b.json"])


def test_render_gives_the_clis_frames(cli, proxy, tmp_path):
    _, gt = proxy
    g = json.loads(gt.read_text())
    R = np.array([f["R"] for f in g["frames"]])
    t = np.array([f["t"] for f in g["frames"]])
    folder = tmp_path / "frames"
    cli.run("render", "--gt", gt, "--out", folder)
    want = np.stack(list(proxypose.read_frames(folder)))
    got = proxypose.render(R, t, size=SIZE, fov_deg=45.0, cube_edge=g["cube_edge"])
    assert got.shape == (24, SIZE[1], SIZE[0], 3) and got.dtype == np.uint8
    assert np.array_equal(got, want)


def test_canonical_pose_is_the_conventions_test_vector():
    R, t = proxypose.canonical_pose((300, 200), size=(512, 512), fov_deg=45.0)
    np.testing.assert_allclose(t, [0.0711929560, -0.0906092168, 1.0], atol=1e-9)
    np.testing.assert_allclose(
        R,
        [[-0.7435450818, -0.0460522374, -0.6670981208],
         [0.4585603794, -0.7612126883, -0.4585603794],
         [-0.4866858225, -0.6468650822, 0.5871136820]],
        atol=1e-9,
    )
    cam = proxypose.camera((512, 512))
    assert abs(cam["fx"] - 618.0386719675123) < 1e-9
    # The rendered canonical frame is tracked back to the same pose.
    frame = proxypose.render(R, t, size=(512, 512))
    tr = proxypose.track(frame, query=(300, 200))
    np.testing.assert_allclose(tr.R[0], R, atol=1e-9)


@pytest.mark.skipif(not have_evo(), reason="evo is not installed (scripts/test-python.sh installs it)")
def test_evo_reads_the_tum_file(proxy, tmp_path):
    video, _ = proxy
    p = tmp_path / "track.tum"
    proxypose.track(video, query=QUERY).to_tum(p)
    r = subprocess.run([shutil.which("evo_traj"), "tum", str(p)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "24 poses" in r.stdout, r.stdout


def test_help_explains_every_argument_with_its_unit():
    doc = proxypose.track.__doc__
    for word in ["source", "query", "fov_deg", "focal_px", "principal_point", "smooth", "degrees", "px"]:
        assert word in doc, word
    table = proxypose.options()
    assert any(o["id"] == "w_at" for o in table)
    # Every option of `proxypose track` that is a setting is listed with its help.
    for o in ["color_threshold", "w_at", "w_ar", "keep_border", "smooth_loss", "huber_px", "suspect_rot_std_deg"]:
        assert f"``{o}" in doc, o
    for f in [proxypose.Track.resmooth, proxypose.render, proxypose.evaluate, proxypose.bundle,
              proxypose.canonical_pose, proxypose.Tracker.push, proxypose.read_track]:
        assert f.__doc__ and len(f.__doc__) > 80, f


EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "python"


@pytest.mark.skipif(not have_evo(), reason="evo (and so matplotlib) is not installed")
@pytest.mark.parametrize("script", ["track_proxy.py", "plot_track.py", "score_with_evo.py"])
def test_the_examples_run(script, tmp_path):
    args = {"track_proxy.py": ["--out", str(tmp_path)], "plot_track.py": ["--out", str(tmp_path / "t.png")]}
    r = subprocess.run([sys.executable, str(EXAMPLES / script), *args.get(script, [])],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout or "ATE" in r.stdout, r.stdout
