#!/usr/bin/env python3
"""Builds the oracle velocity graph used by generator-native's sampler tests.

The graph stands in for the Wan DiT: same inputs (x, y, timestep, first_timestep)
and output (velocity), but it returns the exact rectified-flow velocity toward a
known clean latent X0, so that a correct sampler must land on X0 (plus a known
guidance term, below). Writes velocity.onnx and manifest.json to the folder given
(default: ../tests/fixtures/oracle next to this script).

    python3 -m pip install onnx numpy
    python3 generator-native/export/make_oracle.py

Velocity, per latent frame f, with sigma = timestep / 1000 for f > 0 and
sigma = first_timestep / 1000 for f = 0 (both clamped to >= 1e-6 so that a clean
frame, where x == X0, gives 0 rather than 0/0):

    v = (x - (X0 + K * y)) / sigma

the exact rectified-flow velocity eps - x0 toward the clean latent x0 = X0 + K*y
(for x_t = (1 - sigma) x0 + sigma * eps). The unconditional branch feeds y = 0
and aims at X0; classifier-free guidance with scale g combines the two into
(x - (X0 + g*K*y)) / sigma, so Euler steps from sigma = 1 down to 0 end exactly
at X0 + g*K*y (the last step, to sigma = 0, lands on the target whatever came
before). Any other mix of the branches, or y reaching the unconditional one,
ends elsewhere.

X0[c, f, h, w] = 0.8 * sin(0.37 c + 0.91 f + 1.3 h + 0.53 w + 0.1), computed in
float64 and rounded to float32; the Rust test computes the same formula.
"""

import json
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

C, F, H, W = 16, 13, 8, 8
K = 0.1
SIGMA_FLOOR = 1e-6


def x0():
    c, f, h, w = np.meshgrid(
        np.arange(C), np.arange(F), np.arange(H), np.arange(W), indexing="ij"
    )
    v = 0.8 * np.sin(0.37 * c + 0.91 * f + 1.3 * h + 0.53 * w + 0.1)
    return v.astype(np.float32)


def build():
    lat = [C, F, H, W]
    inputs = [
        helper.make_tensor_value_info("x", TensorProto.FLOAT, lat),
        helper.make_tensor_value_info("y", TensorProto.FLOAT, lat),
        helper.make_tensor_value_info("timestep", TensorProto.FLOAT, [1]),
        helper.make_tensor_value_info("first_timestep", TensorProto.FLOAT, [1]),
    ]
    outputs = [helper.make_tensor_value_info("velocity", TensorProto.FLOAT, lat)]
    mask = np.zeros((1, F, 1, 1), np.float32)
    mask[0, 0] = 1.0
    consts = {
        "X0": x0(),
        "first_mask": mask,
        "other_mask": (1.0 - mask).astype(np.float32),
        "per_mille": np.array([1e-3], np.float32),
        "floor": np.array([SIGMA_FLOOR], np.float32),
        "K": np.array([K], np.float32),
    }
    inits = [numpy_helper.from_array(v, name=k) for k, v in consts.items()]
    n = helper.make_node
    nodes = [
        n("Mul", ["timestep", "per_mille"], ["s_raw"]),
        n("Max", ["s_raw", "floor"], ["s"]),
        n("Mul", ["first_timestep", "per_mille"], ["s0_raw"]),
        n("Max", ["s0_raw", "floor"], ["s0"]),
        # Per-frame sigma, broadcast to [1, F, 1, 1].
        n("Mul", ["s0", "first_mask"], ["s_first"]),
        n("Mul", ["s", "other_mask"], ["s_other"]),
        n("Add", ["s_first", "s_other"], ["s_frame"]),
        n("Mul", ["y", "K"], ["ky"]),
        n("Add", ["X0", "ky"], ["target"]),
        n("Sub", ["x", "target"], ["d"]),
        n("Div", ["d", "s_frame"], ["velocity"]),
    ]
    graph = helper.make_graph(nodes, "oracle_velocity", inputs, outputs, inits)
    model = helper.make_model(
        graph,
        producer_name="proxypose make_oracle.py",
        opset_imports=[helper.make_opsetid("", 17)],
    )
    # IR 8 is read by every ONNX Runtime since 1.14.
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def manifest():
    lat = [C, F, H, W]

    def t(name, shape):
        return {"name": name, "shape": shape, "dtype": "float32"}

    return {
        "format": "proxypose.models/1",
        "description": "oracle velocity graph for tests: v = (x - (X0 + 0.1*y)) / sigma",
        "latent": {"channels": C, "frames": F, "height": H, "width": W},
        "scheduler": {"steps": 50, "shift": 5.0, "first_frame_offset": 500.0, "cfg": 3.0},
        "graphs": {
            "velocity": {
                "file": "velocity.onnx",
                "inputs": [
                    t("x", lat),
                    t("y", lat),
                    t("timestep", [1]),
                    t("first_timestep", [1]),
                ],
                "outputs": [t("velocity", lat)],
            }
        },
    }


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "..", "tests", "fixtures", "oracle")
    os.makedirs(out, exist_ok=True)
    onnx.save(build(), os.path.join(out, "velocity.onnx"))
    with open(os.path.join(out, "manifest.json"), "w") as f:
        json.dump(manifest(), f, indent=2)
        f.write("\n")
    print(out)


if __name__ == "__main__":
    main()
