"""Fixtures of the Python package's tests: the `proxypose` binary they
compare with, and proxy videos rendered by it (so that the tests run in a
clone; the sample cases in ../shared/data/cases are used too when present)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import proxypose

REPO = Path(__file__).resolve().parents[3]
CASES = REPO.parent / "shared" / "data" / "cases"
DEMO = REPO / "generator-native" / "assets" / "demo" / "proxy.mp4"


def _binary():
    env = os.environ.get("PROXYPOSE_BIN")
    if env:
        return [env]
    built = REPO / "target" / "release" / "proxypose"
    if built.exists():
        return [str(built)]
    return ["cargo", "run", "--release", "-q", "-p", "proxypose", "--"]


class Cli:
    """Runs the `proxypose` command line."""

    def __init__(self):
        self.cmd = _binary()

    def run(self, *args, check=True):
        p = subprocess.run(self.cmd + [str(a) for a in args], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"proxypose {' '.join(map(str, args))} failed: {p.stderr}")
        return p

    def error(self, *args):
        """The error line, without "proxypose: error: " (or clap's "error: "
        of a usage error)."""
        p = self.run(*args, check=False)
        assert p.returncode != 0, p.stdout
        for line in p.stderr.splitlines():
            for prefix in ("proxypose: error: ", "error: "):
                if line.startswith(prefix):
                    return line[len(prefix):]
        raise AssertionError(f"no error line in {p.stderr!r}")


@pytest.fixture(scope="session")
def cli():
    return Cli()


def rotation(axis, angle):
    """Rotation about a unit axis by angle (radians)."""
    a = np.asarray(axis, dtype=float)
    a /= np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def moving_poses(query, size, n):
    """A canonical first frame at `query`, then a smooth rotation and drift."""
    R1, t1 = proxypose.canonical_pose(query, size=size)
    Rs, ts = [], []
    for i in range(n):
        Rs.append(rotation([0.3, 1.0, 0.2], 0.03 * i) @ R1)
        ts.append(t1 + np.array([0.004, -0.002, 0.01]) * i)
    return np.array(Rs), np.array(ts)


def write_gt(path, query, size, Rs, ts):
    cam = proxypose.camera(size)
    gt = {
        "intrinsics": {k: cam[k] for k in ("fx", "fy", "cx", "cy", "width", "height")},
        "query": list(query),
        "cube_edge": cam["cube_edge"],
        "frames": [{"R": R.tolist(), "t": t.tolist()} for R, t in zip(Rs, ts)],
    }
    Path(path).write_text(json.dumps(gt))
    return gt


QUERY = (140.0, 150.0)
SIZE = (256, 256)


@pytest.fixture(scope="session")
def proxy(tmp_path_factory, cli):
    """A 24-frame 256x256 H.264 proxy rendered by `proxypose render` from a
    ground truth: (video path, gt path)."""
    d = tmp_path_factory.mktemp("proxy")
    Rs, ts = moving_poses(QUERY, SIZE, 24)
    gt = d / "gt.json"
    write_gt(gt, QUERY, SIZE, Rs, ts)
    video = d / "proxy.mp4"
    cli.run("render", "--gt", gt, "--out", video)
    return video, gt


def sample_videos():
    """The bundled demo proxy, and the first sample case when ../shared is here."""
    out = [pytest.param(DEMO, id="demo")]
    case = CASES / "clean-50" / "video.mp4"
    if case.exists():
        out.append(pytest.param(case, id="clean-50"))
    else:
        out.append(pytest.param(case, id="clean-50", marks=pytest.mark.skip(reason=f"{CASES} is absent")))
    return out


def have_evo():
    return shutil.which("evo_traj") is not None
