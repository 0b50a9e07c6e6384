"""Compares `proxypose generate --steps 0 --save-inputs` with the released
pipeline's preparation computed with OpenCV, on random sources of several
sizes and queries near each edge and in the centre.

It checks the crop box (`x1 = int(clip(u - side // 2, 0, W - side))`), the
query in crop pixels (`int((u - x1) * 512 / side)`) and every pixel of the
resized clip against `cv2.resize(..., interpolation=cv2.INTER_LINEAR)`, and
prints the number of differing values per case.

    python3 -m venv /tmp/cv && /tmp/cv/bin/pip install opencv-python-headless numpy
    cargo build --release -p proxypose
    /tmp/cv/bin/python generator-native/export/check_inputs_opencv.py target/release/proxypose

The model folder is the tiny test folder with its manifest rescaled to
512 x 512 (no graph runs with --steps 0).
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TINY = os.path.join(HERE, "..", "tests", "fixtures", "tiny")
SIDE = 512


def models_512(root):
    """The tiny folder with a 512 x 512 manifest, graphs linked."""
    m = os.path.join(root, "models512")
    os.makedirs(m)
    for f in os.listdir(TINY):
        if f != "manifest.json":
            os.symlink(os.path.abspath(os.path.join(TINY, f)), os.path.join(m, f))
    with open(os.path.join(TINY, "manifest.json")) as fh:
        v = json.load(fh)
    v["video"].update(width=SIDE, height=SIDE)
    v["latent"].update(width=SIDE // 8, height=SIDE // 8)

    def rescale(x):
        if isinstance(x, dict):
            for k, y in x.items():
                if k == "shape" and len(y) == 5:
                    x[k] = y[:3] + [{64: SIDE, 8: SIDE // 8}.get(d, d) for d in y[3:]]
                else:
                    rescale(y)
        elif isinstance(x, list):
            for y in x:
                rescale(y)

    rescale(v["graphs"])
    with open(os.path.join(m, "manifest.json"), "w") as fh:
        json.dump(v, fh)
    return m


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("proxypose", help="the proxypose binary")
    args = ap.parse_args()
    root = tempfile.mkdtemp(prefix="check-inputs-")
    try:
        models = models_512(root)
        rng = np.random.default_rng(0)
        worst = 0
        sizes = [(1920, 1080), (1280, 720), (720, 1280), (480, 480), (1024, 1024), (1000, 700)]
        for w, h in sizes:
            src = os.path.join(root, f"src{w}x{h}")
            os.makedirs(src)
            img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
            yy, xx = np.mgrid[0:h, 0:w]
            img[: h // 2] = ((xx[: h // 2, :, None] * 3 + yy[: h // 2, :, None] * 5) % 256).astype(np.uint8)
            cv2.imwrite(os.path.join(src, "000.png"), img[..., ::-1])
            for u, v in [(w / 2, h / 2), (3, h / 2), (w - 2, h / 3), (w / 3 + 0.6, 1), (w / 2, h - 1)]:
                out = os.path.join(root, "inputs")
                shutil.rmtree(out, ignore_errors=True)
                cmd = [args.proxypose, "generate", src, "--query", f"{u},{v}", "--models", models,
                       "--steps", "0", "--save-inputs", out, "--pad-short"]
                r = subprocess.run(cmd, capture_output=True, text=True)
                if r.returncode != 0:
                    sys.exit(f"{' '.join(cmd)}: {r.stderr}")
                with open(os.path.join(out, "camera.json")) as fh:
                    cam = json.load(fh)
                side = min(w, h)
                x1 = int(np.clip(u - side // 2, 0, w - side))
                y1 = int(np.clip(v - side // 2, 0, h - side))
                s = SIDE / side
                box_ok = cam["crop_box"] == [x1, y1, x1 + side, y1 + side]
                query_ok = cam["query"] == [int((u - x1) * s), int((v - y1) * s)]
                want = cv2.resize(img[y1:y1 + side, x1:x1 + side], (SIDE, SIDE),
                                  interpolation=cv2.INTER_LINEAR)
                got = cv2.imread(os.path.join(out, "clip", "000.png"))[..., ::-1]
                d = np.abs(got.astype(int) - want.astype(int))
                print(f"{w}x{h} query ({u:g}, {v:g}): crop box {'ok' if box_ok else 'DIFFERS'}, "
                      f"query {'ok' if query_ok else 'DIFFERS'}, "
                      f"{int((d > 0).sum())} of {d.size} values differ (max {d.max()})")
                worst = max(worst, d.max(), 0 if box_ok and query_ok else 255)
        print(f"OpenCV {cv2.__version__}: largest difference {worst}")
        sys.exit(0 if worst == 0 else 1)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
