"""Score a track against ground truth with evo, and with proxypose's own metrics.

    python score_with_evo.py [PROXY.mp4 GT.json]

Defaults to the bundled example and its ground truth. evo reads the TUM file
the track writes (`evo_traj tum track.tum` reads the same); the ground truth's
poses are handed to evo as matrices. evo's APE here is the translation error of
the cube centre after evo's own alignment (SE(3) Umeyama), which is not the
paper's protocol; proxypose.evaluate gives the paper's numbers (poses relative
to frame 1, depth scale aligned there), those of `proxypose eval`.
"""

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from evo.core import metrics, sync
from evo.core.trajectory import PoseTrajectory3D
from evo.tools import file_interface

import proxypose

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo"


def main():
    video = Path(sys.argv[1]) if len(sys.argv) > 1 else DEMO / "proxy.mp4"
    gt_path = Path(sys.argv[2]) if len(sys.argv) > 2 else DEMO / "gt.json"
    gt = json.loads(gt_path.read_text())
    track = proxypose.track(video, query=gt.get("query"))

    with tempfile.TemporaryDirectory() as d:
        tum = Path(d) / "track.tum"
        track.to_tum(tum)
        est = file_interface.read_tum_trajectory_file(str(tum))
    poses = []
    for f in gt["frames"]:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = np.array(f["R"]), np.array(f["t"])
        poses.append(T)
    ref = PoseTrajectory3D(poses_se3=poses, timestamps=est.timestamps.copy())
    ref, est = sync.associate_trajectories(ref, est)
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    print(f"evo: {est.num_poses} poses, APE (translation, SE(3)-aligned) RMSE "
          f"{ape.get_statistic(metrics.StatisticsType.rmse):.5f} scene units")

    m = proxypose.evaluate(track, gt_path)
    print(f"proxypose: ATE {m['ate']:.5f}, ARE {m['are_deg']:.3f} deg, RPE-t {m['rpe_t']:.5f}, "
          f"RPE-r {m['rpe_r_deg']:.3f} deg, 2D-dist {m['dist_2d_px']:.3f} px")


if __name__ == "__main__":
    main()
