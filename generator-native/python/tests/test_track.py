"""Tracking from Python is the command line's tracking: the same decoder,
frame loop and writers, so the same bytes."""

import gc
import resource
import threading
import time
import weakref

import numpy as np
import pytest

import proxypose
from conftest import DEMO, QUERY, SIZE, moving_poses, sample_videos


def cli_track(cli, video, tmp_path, *options):
    out = tmp_path / "cli.json"
    csv, tum = tmp_path / "cli.csv", tmp_path / "cli.tum"
    cli.run("track", video, "--out", out, "--csv", csv, "--tum", tum, *options)
    return out.read_text(), csv.read_text(), tum.read_text()


def test_a_rendered_proxy_tracks_to_the_clis_bytes(cli, proxy, tmp_path):
    video, _ = proxy
    want = cli_track(cli, video, tmp_path, "--query", "140,150")
    t = proxypose.track(video, query=QUERY)
    assert (t.to_json(), t.to_csv(), t.to_tum()) == want
    assert len(t) == 24 and t.R.shape == (24, 3, 3) and t.t.shape == (24, 3)
    assert (t.status == "detected").all()
    assert t.query == QUERY and t.intrinsics["width"] == SIZE[0]
    # Written files are the same bytes too.
    t.to_json(tmp_path / "py.json")
    assert (tmp_path / "py.json").read_text() == want[0]


@pytest.mark.parametrize("video", sample_videos())
def test_sample_proxies_track_to_the_clis_bytes(cli, video, tmp_path):
    want = cli_track(cli, video, tmp_path)
    t = proxypose.track(str(video))
    assert (t.to_json(), t.to_csv(), t.to_tum()) == want


def test_options_are_the_clis_options(cli, proxy, tmp_path):
    video, _ = proxy
    want = cli_track(
        cli, video, tmp_path, "--fov-deg", "50", "--w-at", "20000", "--keep-border",
        "--smooth-loss", "cauchy", "--color-threshold", "60",
    )
    t = proxypose.track(video, fov_deg=50, w_at=2e4, keep_border=True, smooth_loss="cauchy", color_threshold=60)
    assert t.to_json() == want[0]
    want = cli_track(cli, video, tmp_path, "--focal", "300", "--principal-point", "128,127", "--no-smooth")
    t = proxypose.track(video, focal_px=300, principal_point=(128, 127), smooth=False)
    assert t.to_json() == want[0] and not t.smoothed


def test_arrays_in_give_the_track_of_the_path(proxy):
    video, _ = proxy
    from_path = proxypose.track(video, query=QUERY).to_json()
    frames = np.stack(list(proxypose.read_frames(video)))
    assert frames.shape == (24, SIZE[1], SIZE[0], 3) and frames.dtype == np.uint8
    assert proxypose.track(frames, query=QUERY).to_json() == from_path
    assert proxypose.track(list(frames), query=QUERY).to_json() == from_path
    assert proxypose.track((f for f in frames), query=QUERY).to_json() == from_path
    tracker = proxypose.Tracker(query=QUERY)
    reports = [tracker.push(f) for f in frames]
    assert reports[0]["index"] == 0 and reports[0]["status"] == "detected" and reports[0]["faces"] == 3
    assert tracker.frames == 24
    assert tracker.finish().to_json() == from_path


def test_a_generator_of_frames_is_tracked_in_bounded_memory():
    """300 frames of 512x512 (225 MiB if held) from a generator: the package
    keeps none of them, and the process grows by far less than they weigh."""
    n, size = 300, (512, 512)
    Rs, ts = moving_poses((300, 200), size, 40)
    Rs = np.concatenate([Rs, Rs[::-1]] * 4)
    ts = np.concatenate([ts, ts[::-1]] * 4)
    alive = []
    most_alive = 0

    def frames():
        nonlocal most_alive
        for i in range(n):
            f = proxypose.render(Rs[i], ts[i], size=size)[0]
            alive.append(weakref.ref(f))
            gc.collect()
            most_alive = max(most_alive, sum(r() is not None for r in alive))
            yield f
            del f

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    t = proxypose.track(frames(), query=(300, 200))
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    assert len(t) == n
    assert (t.status == "detected").sum() > 0.9 * n
    assert most_alive <= 2, f"{most_alive} frames held at once"
    assert grown_mib < 100, f"peak memory grew by {grown_mib:.0f} MiB for {n * 0.75:.0f} MiB of frames"


def test_resmooth_equals_a_fresh_run_with_the_weights(proxy):
    video, _ = proxy
    t = proxypose.track(video, query=QUERY)
    fresh = proxypose.track(video, query=QUERY, w_at=5e3, w_ar=300.0)
    again = t.resmooth(w_at=5e3, w_ar=300.0)
    assert again.to_json() == fresh.to_json()
    assert t.to_json() == proxypose.track(video, query=QUERY).to_json()  # unchanged
    raw = t.resmooth(smooth=False)
    assert raw.to_json() == proxypose.track(video, query=QUERY, smooth=False).to_json()


def test_read_track_round_trips_the_file(proxy, tmp_path):
    video, _ = proxy
    t = proxypose.track(video, query=QUERY)
    p = tmp_path / "t.json"
    t.to_json(p)
    r = proxypose.read_track(p)
    assert r.to_json() == t.to_json() and r.to_csv() == t.to_csv()
    assert np.array_equal(r.R, t.R) and np.array_equal(r.t, t.t)
    assert r.settings == t.settings and r.settings["query"] == list(QUERY)
    assert r.resmooth(w_at=5e3).to_json() == t.resmooth(w_at=5e3).to_json()


def test_the_gil_is_released_while_the_solver_works():
    ticks = 0
    done = threading.Event()

    def work():
        for _ in range(2):
            proxypose.track(DEMO)
        done.set()

    th = threading.Thread(target=work)
    start = time.perf_counter()
    th.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    th.join()
    elapsed = time.perf_counter() - start
    # Held for the whole run, the main thread would not tick while the
    # solver works (a few ticks between the calls); released, it ticks about
    # once a millisecond, and at least every 20 ms on a loaded machine.
    assert ticks > elapsed / 0.02, (ticks, elapsed)
