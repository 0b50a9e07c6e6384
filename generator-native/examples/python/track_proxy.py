"""Track a proxy video and write the track's files.

    python track_proxy.py [PROXY.mp4] [--query U,V] [--out DIR]

Without a video it tracks the bundled example (generator-native/assets/demo).
The files are the bytes `proxypose track --out --csv --tum` writes.
"""

import argparse
from pathlib import Path

import proxypose

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo" / "proxy.mp4"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", nargs="?", default=str(DEMO), help="proxy video or frame folder")
    p.add_argument("--query", help="U,V: the marked pixel, px (default: found in frame 1)")
    p.add_argument("--out", default=".", help="folder for track.json, track.csv, track.tum")
    a = p.parse_args()
    query = tuple(float(x) for x in a.query.split(",")) if a.query else None

    track = proxypose.track(a.video, query=query)
    print(track)
    print(f"  mean RMS {track.rms_px[track.status == 'detected'].mean():.3f} px, "
          f"last position {track.t[-1].round(4)} (scene units)")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    track.to_json(out / "track.json")
    track.to_csv(out / "track.csv")
    track.to_tum(out / "track.tum")
    print(f"  wrote {out / 'track.json'}, {out / 'track.csv'}, {out / 'track.tum'}")


if __name__ == "__main__":
    main()
