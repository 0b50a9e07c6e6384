"""Plot a track's rotation, translation and reprojection error with matplotlib.

    python plot_track.py [PROXY.mp4 | TRACK.json] [--out track.png]

A video is tracked first (the bundled example by default); a track file is read.
Rotation is shown relative to frame 1 as an axis-angle vector (degrees),
translation in scene units (frame 1's cube centre at depth 1).
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import proxypose  # noqa: E402

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo" / "proxy.mp4"


def axis_angle_deg(R):
    """Axis-angle vectors (degrees) of rotation matrices (N, 3, 3)."""
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1)
    angle = np.arccos(cos)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.sin(angle)
    scale = np.where(s > 1e-12, angle / (2 * np.where(s > 1e-12, s, 1)), 0.5)
    return np.degrees(w * scale[:, None])


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", nargs="?", default=str(DEMO), help="proxy video, frame folder or track JSON")
    p.add_argument("--out", default="track.png", help="the PNG to write")
    a = p.parse_args()
    if a.input.endswith(".json"):
        track = proxypose.read_track(a.input)
    else:
        track = proxypose.track(a.input)

    rel = track.R @ track.R[0].T  # rotation since frame 1, camera frame
    frames = np.arange(len(track))
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, name in enumerate("xyz"):
        ax[0].plot(frames, axis_angle_deg(rel)[:, i], label=f"r{name}")
        ax[1].plot(frames, track.t[:, i], label=f"t{name}")
    ax[0].set_ylabel("rotation since frame 1 (deg)")
    ax[1].set_ylabel("translation (scene units)")
    ax[2].plot(frames, track.rms_px, "k.-", label="RMS")
    ax[2].set_ylabel("reprojection RMS (px)")
    ax[2].set_xlabel("frame")
    for f in frames[track.suspect]:
        for x in ax:
            x.axvspan(f - 0.5, f + 0.5, color="red", alpha=0.15, lw=0)
    for x in ax:
        x.legend(loc="upper right")
        x.grid(alpha=0.3)
    fig.suptitle(f"{Path(a.input).name}: {len(track)} frames, {int(track.suspect.sum())} suspect")
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
