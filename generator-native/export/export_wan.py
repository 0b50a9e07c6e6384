#!/usr/bin/env python3
"""Builds a ProxyPose model folder (proxypose.models/1) for `proxypose generate`.

Two modes:

  python export_wan.py --tiny OUT_DIR
      A randomly initialised Wan of tiny size (2 DiT blocks of width 64, a VAE
      of base width 4, 64x64 frames), with a random LoRA merged through the same
      code path as the real one. Every graph is checked: ONNX Runtime against
      PyTorch (relative error <= 1e-3 in fp32), and the token-concatenation
      forward against DiffSynth's own DiT block and RoPE. This is how
      generator-native/tests/fixtures/tiny was made (see its README).

  python export_wan.py --wan WAN_DIR --lora LORA.safetensors \
                       (--prompt-embedding PROMPT.npy | --t5 T5.pth --tokenizer DIR) OUT_DIR
      The real model: Wan2.1-T2V-14B's DiT shards (*.safetensors in WAN_DIR)
      with the ProxyPose LoRA merged, the Wan 2.1 VAE (Wan2.1_VAE.pth in
      WAN_DIR), at 512x512 and 49 frames, and the fixed prompt's T5 embedding.

The DiT graph is the token-concatenation forward of the released pipeline
(docs/conventions.md, Generation: DiT with token concatenation): source
latents y and proxy latents x are patchified by the same patch embedding and
concatenated (source first); source tokens are modulated with timestep 0, the
first latent frame's proxy tokens with `first_timestep`, the other proxy tokens
with `timestep`; RoPE is Wan's 3D RoPE with the last complex frequency of the
width axis set to -1 for proxy tokens; the output is the velocity of the proxy
tokens. One graph serves
both guidance branches (the caller passes y = 0 for the unconditional one).
The VAE graphs take and return latents normalised with the Wan 2.1 VAE's
per-channel mean and std (inside the graphs).

Requires: torch, onnx, onnxscript, onnxruntime, numpy, safetensors, diffsynth
(see requirements.txt).
"""

import argparse
import json
import warnings
import math
import os
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from diffsynth.models.wan_video_dit import (
    WanModel,
    precompute_freqs_cis_3d,
    rope_apply,
    sinusoidal_embedding_1d,
)
from diffsynth.models.wan_video_vae import VideoVAE_, WanVideoVAE

FORMAT = "proxypose.models/1"
OPSET = 23

# The released pipeline's prompt (paper, Supp. A.1).
PROMPT = (
    "A perfectly geometric cube rotating slowly in place against a pure black background. "
    "The center of the cube is rigidly attached to the surface of the object it is tracking. "
    "The cube has six different solid-colored faces: red, green, blue, yellow, white, and cyan. "
    "Each color is assigned to one face and remains permanently attached to that same face "
    "throughout the entire video as the cube rotates. Sharp edges, flat faces, no texture, "
    "no gradients, no reflections, no shadows, no extra objects, static camera, high contrast."
)

# Wan2.1-T2V-14B (DiffSynth's config for it).
WAN_14B = dict(
    dim=5120, in_dim=16, ffn_dim=13824, out_dim=16, text_dim=4096, freq_dim=256,
    eps=1e-6, patch_size=(1, 2, 2), num_heads=40, num_layers=40, has_image_input=False,
)
# An intermediate size for measuring the real path's memory on synthetic
# checkpoints (smoke_real_path.py --config mid): Wan2.1-T2V-1.3B's width,
# heads and FFN with 12 of its 30 blocks and the 14B's text width, 0.58 B
# parameters (1.17 GB in float16), so that the weights dominate the RSS.
MID = dict(WAN_14B, dim=1536, ffn_dim=8960, num_heads=12, num_layers=12)
TINY = dict(
    dim=64, in_dim=16, ffn_dim=128, out_dim=16, text_dim=32, freq_dim=256,
    eps=1e-6, patch_size=(1, 2, 2), num_heads=2, num_layers=2, has_image_input=False,
)


# ---------------------------------------------------------------- the DiT ---

class RealRope(nn.Module):
    """Wan's 3D RoPE with real arithmetic (ONNX has no complex tensors).

    `freqs` is DiffSynth's complex table for the token grid; the rotation of
    each (even, odd) channel pair by the angle of its entry is the same
    product `rope_apply` computes with complex numbers."""

    def __init__(self, freqs: torch.Tensor):
        super().__init__()
        # freqs: [L, 1, D/2] complex -> cos, sin [1, L, 1, D/2]
        f = freqs[:, 0, :]
        self.register_buffer("cos", f.real.float()[None, :, None, :], persistent=False)
        self.register_buffer("sin", f.imag.float()[None, :, None, :], persistent=False)

    def forward(self, x: torch.Tensor, num_heads: int) -> torch.Tensor:
        b, s, c = x.shape
        x = x.reshape(b, s, num_heads, c // num_heads // 2, 2)
        a, bb = x[..., 0], x[..., 1]
        out = torch.stack((a * self.cos - bb * self.sin, a * self.sin + bb * self.cos), dim=-1)
        return out.reshape(b, s, c)


def stream_freqs(wan: WanModel, f: int, h: int, w: int) -> torch.Tensor:
    """RoPE table for [source tokens; proxy tokens] on an f x h x w grid."""
    grid = torch.cat([
        wan.freqs[0][:f].view(f, 1, 1, -1).expand(f, h, w, -1),
        wan.freqs[1][:h].view(1, h, 1, -1).expand(f, h, w, -1),
        wan.freqs[2][:w].view(1, 1, w, -1).expand(f, h, w, -1),
    ], dim=-1).reshape(f * h * w, 1, -1)
    proxy = grid.clone()
    # The width axis is the last block of complex entries; its last entry
    # becomes the stream flag: -1 = e^{i pi} for proxy tokens.
    proxy[:, :, -1] = torch.complex(torch.tensor(-1.0, dtype=torch.float64),
                                    torch.tensor(0.0, dtype=torch.float64)).to(grid.dtype)
    return torch.cat([grid, proxy], dim=0)


def attention(q, k, v, num_heads):
    b, s, c = q.shape
    d = c // num_heads
    q = q.reshape(b, s, num_heads, d).transpose(1, 2)
    k = k.reshape(b, k.shape[1], num_heads, d).transpose(1, 2)
    v = v.reshape(b, v.shape[1], num_heads, d).transpose(1, 2)
    x = F.scaled_dot_product_attention(q, k, v)
    return x.transpose(1, 2).reshape(b, s, c)


class TokenConcatDiT(nn.Module):
    """The ProxyPose DiT forward over a DiffSynth WanModel's weights.

    Inputs: x, y [1, C, F, h, w]; timestep, first_timestep [1]; context
    [1, L, text_dim]. Output: the velocity of x, [1, C, F, h, w].

    Modulation is applied per token segment (source / first proxy frame /
    other proxy frames) by broadcasting, which is what a per-token timestep
    amounts to, without materialising a [tokens, 6, dim] tensor.

    The output head modulates the first proxy frame's tokens with
    `first_timestep` and the others with `timestep`; the released forward
    (inference/diffsynth_patches.py) uses the global timestep for every token
    in the head. Only frame 0's velocity differs, and both samplers discard
    it (frame 0 is replaced by the clean first-frame latent), so the sampled
    proxies agree."""

    def __init__(self, wan: WanModel, latent_shape):
        super().__init__()
        self.wan = wan
        c, f, h, w = latent_shape
        pt, ph, pw = wan.patch_size
        self.grid = (f // pt, h // ph, w // pw)
        gf, gh, gw = self.grid
        self.n = gf * gh * gw          # tokens per stream
        self.n1 = gh * gw              # proxy tokens of the first latent frame
        self.rope = RealRope(stream_freqs(wan, gf, gh, gw))

    def patchify(self, z):
        t = self.wan.patch_embedding(z)                  # [1, dim, f, h, w]
        return t.flatten(2).transpose(1, 2)              # [1, N, dim]

    def segments(self, x):
        return x[:, : self.n], x[:, self.n: self.n + self.n1], x[:, self.n + self.n1:]

    def forward(self, x, y, timestep, first_timestep, context):
        wan = self.wan
        dim = wan.dim
        tokens = torch.cat([self.patchify(y), self.patchify(x)], dim=1)
        ts = torch.cat([torch.zeros_like(timestep), first_timestep, timestep])  # [3]
        t = wan.time_embedding(sinusoidal_embedding_1d(wan.freq_dim, ts).to(x.dtype))  # [3, dim]
        t_mod = wan.time_projection(t).unflatten(1, (6, dim))                          # [3, 6, dim]
        ctx = wan.text_embedding(context)
        heads = wan.blocks[0].num_heads
        for block in wan.blocks:
            mod = block.modulation.to(t_mod.dtype) + t_mod   # [3, 6, dim]

            def seg_mod(k, h_):
                # h_: normalised tokens; k: which of the six vectors pair.
                parts = self.segments(h_)
                outs = [p * (1 + mod[i, k + 1]) + mod[i, k] for i, p in enumerate(parts)]
                return torch.cat(outs, dim=1)

            def seg_gate(k, r):
                parts = self.segments(r)
                return torch.cat([p * mod[i, k] for i, p in enumerate(parts)], dim=1)

            sa = block.self_attn
            hx = seg_mod(0, block.norm1(tokens))
            q = self.rope(sa.norm_q(sa.q(hx)), heads)
            k = self.rope(sa.norm_k(sa.k(hx)), heads)
            tokens = tokens + seg_gate(2, sa.o(attention(q, k, sa.v(hx), heads)))
            ca = block.cross_attn
            hx = block.norm3(tokens)
            tokens = tokens + ca.o(attention(ca.norm_q(ca.q(hx)), ca.norm_k(ca.k(ctx)), ca.v(ctx), heads))
            hx = seg_mod(3, block.norm2(tokens))
            tokens = tokens + seg_gate(5, block.ffn(hx))
        # Head on the proxy tokens: frame 0 with the first-frame timestep (the
        # released head uses the global one; frame 0's output is discarded).
        head = wan.head
        proxy = tokens[:, self.n:]
        hm = head.modulation.to(t.dtype) + t[:, None, :]    # [3, 2, dim]
        normed = head.norm(proxy)
        first, rest = normed[:, : self.n1], normed[:, self.n1:]
        first = first * (1 + hm[1, 1]) + hm[1, 0]
        rest = rest * (1 + hm[2, 1]) + hm[2, 0]
        out = head.head(torch.cat([first, rest], dim=1))
        return wan.unpatchify(out, self.grid)


class CastIO(nn.Module):
    """Runs `inner` in a narrower float type behind float32 inputs and
    outputs, so that the manifest and the Rust side stay float32 while the
    weights (14B parameters: 56 GB in float32) take half the memory."""

    def __init__(self, inner: nn.Module, dtype: torch.dtype):
        super().__init__()
        self.inner = inner.to(dtype)
        self.dtype = dtype

    def forward(self, x, y, timestep, first_timestep, context):
        d = self.dtype
        out = self.inner(x.to(d), y.to(d), timestep, first_timestep, context.to(d))
        return out.float()


def check_against_diffsynth(wan: WanModel, latent_shape, text_len):
    """The real-valued RoPE and the segment-wise block equal DiffSynth's own
    complex RoPE and DiTBlock when every token has the same timestep."""
    torch.manual_seed(1)
    dit = TokenConcatDiT(wan, latent_shape).eval()
    gf, gh, gw = dit.grid
    freqs = stream_freqs(wan, gf, gh, gw)
    heads = wan.blocks[0].num_heads
    q = torch.randn(1, 2 * dit.n, wan.dim)
    ref = rope_apply(q, freqs, heads)
    got = dit.rope(q, heads)
    rope_err = (ref - got).abs().max().item()
    assert rope_err < 1e-5, f"RoPE differs from DiffSynth's by {rope_err}"
    # One block, uniform timestep: ours vs DiffSynth's DiTBlock.forward.
    block = wan.blocks[0]
    tokens = torch.randn(1, 2 * dit.n, wan.dim)
    ctx = wan.text_embedding(torch.randn(1, text_len, wan.text_embedding[0].in_features))
    t = wan.time_embedding(sinusoidal_embedding_1d(wan.freq_dim, torch.tensor([321.0])))
    t_mod = wan.time_projection(t).unflatten(1, (6, wan.dim))
    with torch.no_grad():
        want = block(tokens, ctx, t_mod, freqs)
        mod = block.modulation + t_mod[0]
        hx = block.norm1(tokens) * (1 + mod[0, 1]) + mod[0, 0]
        sa = block.self_attn
        qq = dit.rope(sa.norm_q(sa.q(hx)), heads)
        kk = dit.rope(sa.norm_k(sa.k(hx)), heads)
        x = tokens + mod[0, 2] * sa.o(attention(qq, kk, sa.v(hx), heads))
        ca = block.cross_attn
        hx = block.norm3(x)
        x = x + ca.o(attention(ca.norm_q(ca.q(hx)), ca.norm_k(ca.k(ctx)), ca.v(ctx), heads))
        hx = block.norm2(x) * (1 + mod[0, 4]) + mod[0, 3]
        x = x + mod[0, 5] * block.ffn(hx)
    err = ((want - x).abs().max() / want.abs().max()).item()
    assert err < 1e-5, f"block differs from DiffSynth's DiTBlock by {err} (relative)"
    print(f"  token-concat forward vs DiffSynth: RoPE {rope_err:.1e}, block rel. {err:.1e}")


# --------------------------------------------------------------- the VAE ---

class Encode(nn.Module):
    """Clip [1, 3, F, H, W] in [-1, 1] -> normalised latent mean."""

    def __init__(self, vae: VideoVAE_, mean, std):
        super().__init__()
        self.vae = vae
        self.scale = [mean, 1.0 / std]

    def forward(self, video):
        return self.vae.encode(video, self.scale)


class Decode(nn.Module):
    """Normalised latents -> clip in [-1, 1]."""

    def __init__(self, vae: VideoVAE_, mean, std):
        super().__init__()
        self.vae = vae
        self.scale = [mean, 1.0 / std]

    def forward(self, z):
        return self.vae.decode(z, self.scale).clamp(-1.0, 1.0)


# ------------------------------------------------------------------ LoRA ---

def lora_pairs(lora: dict) -> dict:
    """{model weight name: (adapter name, A, B)} for every (lora_A, lora_B)
    pair in `lora`.

    Keys as DiffSynth/PEFT write them: `<module>.lora_A[.default].weight` and
    `<module>.lora_B[.default].weight` (also `lora_down`/`lora_up`), with an
    optional `diffusion_model.` / `pipe.dit.` prefix. An adapter without its A
    or B matrix is an error.

    A `<module>.alpha` key (kohya-style files) scales that adapter's A by
    alpha / rank, as DiffSynth's loader does (2.1.12,
    `GeneralLoRALoader.convert_state_dict`), so that the model merged here is
    the one the released pipeline loads."""
    pairs = {}
    alphas = {}
    for key, value in lora.items():
        if key.endswith(".alpha"):
            alphas[key[: -len(".alpha")]] = float(value)
            continue
        for a_tag, b_tag in ((".lora_A", ".lora_B"), (".lora_down", ".lora_up")):
            if a_tag in key:
                base = key.split(a_tag)[0]
                pairs.setdefault(base, {})["A"] = value
            elif b_tag in key:
                base = key.split(b_tag)[0]
                pairs.setdefault(base, {})["B"] = value
    out = {}
    for base, ab in sorted(pairs.items()):
        name = base
        for prefix in ("diffusion_model.", "pipe.dit.", "dit."):
            if name.startswith(prefix):
                name = name[len(prefix):]
        if "A" not in ab or "B" not in ab:
            raise SystemExit(f"LoRA: adapter {base} lacks its A or B matrix")
        a = ab["A"]
        if base in alphas:
            a = a.float() * (alphas[base] / a.shape[0])
        out[name + ".weight"] = (base, a, ab["B"])
    return out


def lora_delta(base, a, b, shape, alpha_over_rank):
    """(alpha / r) B A in float32, checked against the weight's shape;
    `alpha_over_rank` is the loader's scale (DiffSynth's `alpha` argument,
    1.0 in the released configuration), on top of any per-adapter
    `.alpha` the file has (`lora_pairs`)."""
    delta = b.float() @ a.float()
    if delta.shape != shape:
        raise SystemExit(f"LoRA: {base} has shape {tuple(delta.shape)}, the weight {tuple(shape)}")
    return alpha_over_rank * delta


def merge_lora(model: nn.Module, lora: dict, alpha_over_rank: float = 1.0) -> int:
    """W += (alpha / r) B A for every (lora_A, lora_B) pair in `lora` (keys:
    see `lora_pairs`). Returns the number of merged matrices; an adapter whose
    module is missing is an error."""
    params = dict(model.named_parameters())
    merged = 0
    for name, (base, a, b) in lora_pairs(lora).items():
        target = params.get(name)
        if target is None:
            raise SystemExit(f"LoRA: no weight {name} in the model for adapter {base}")
        delta = lora_delta(base, a, b, target.shape, alpha_over_rank)
        with torch.no_grad():
            target.add_(delta.to(target.dtype))
        merged += 1
    return merged


def random_lora(model: nn.Module, rank: int, seed: int) -> dict:
    """A LoRA in DiffSynth's key format on the layers the paper adapts
    (q, k, v, o of self- and cross-attention, ffn.0 and ffn.2)."""
    g = torch.Generator().manual_seed(seed)
    out = {}
    for name, p in model.named_parameters():
        if not name.endswith(".weight") or p.ndim != 2:
            continue
        mod = name[: -len(".weight")]
        if not (any(mod.endswith(s) for s in (".q", ".k", ".v", ".o")) and "attn" in mod
                or mod.endswith("ffn.0") or mod.endswith("ffn.2")):
            continue
        out[f"{mod}.lora_A.default.weight"] = torch.randn(rank, p.shape[1], generator=g) * 0.02
        out[f"{mod}.lora_B.default.weight"] = torch.randn(p.shape[0], rank, generator=g) * 0.02
    return out


# --------------------------------------------------------------- export ---

def spec(name, shape):
    return {"name": name, "shape": list(shape), "dtype": "float32"}


def export(module, args, names, out_names, path, external):
    module = module.eval()
    with torch.no_grad():
        # Opset 23 turns scaled_dot_product_attention into ONNX's Attention
        # op, which ONNX Runtime's CUDA provider runs with flash or
        # memory-efficient kernels: unfused, the 2 x 13,312-token self-attention
        # of the real model would need a 56 GB score matrix per layer.
        prog = torch.onnx.export(
            module, tuple(args), dynamo=True, input_names=names, output_names=out_names,
            external_data=external, optimize=True, verbose=False, opset_version=OPSET,
        )
        prog.save(str(path), external_data=external)
    strip_metadata(path)


def strip_metadata(path):
    """Drops the exporter's per-node metadata (source paths, stack traces,
    FX names): three quarters of a small graph's bytes, and local paths
    that do not belong in a model file."""
    import onnx

    m = onnx.load(str(path), load_external_data=False)
    for n in m.graph.node:
        del n.metadata_props[:]
        n.doc_string = ""
    del m.graph.value_info[:]
    del m.metadata_props[:]
    m.doc_string = ""
    onnx.save(m, str(path))


def ort_check(path, names, args, want, tol=1e-3):
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {n: a.numpy() for n, a in zip(names, args)})[0]
    want = want.numpy()
    err = float(np.abs(got - want).max() / max(np.abs(want).max(), 1e-12))
    status = "ok" if err <= tol else "FAILED"
    print(f"  {path.name}: ONNX Runtime vs PyTorch relative error {err:.2e} ({status})")
    if err > tol:
        raise SystemExit(f"{path}: ONNX Runtime and PyTorch differ by {err:.2e} > {tol}")
    return err


def build(out: Path, wan: WanModel, vae: VideoVAE_, mean, std, prompt: np.ndarray,
          size: int, frames: int, check: bool, external: bool, notes: dict,
          reference: bool = False, dtype: str = "float32", reference_wan: WanModel = None):
    """Writes the model folder. `wan` may hold its weights in `dtype`
    already (then CastIO casts only the RoPE tables); with `check` and a
    `dtype` other than float32, `reference_wan` is the float32 model the
    DiT graph is checked against (by default a copy of `wan` in float32)."""
    out.mkdir(parents=True, exist_ok=True)
    lat = (16, (frames - 1) // 4 + 1, size // 8, size // 8)
    c, lf, lh, lw = lat
    x_shape = (1,) + lat
    clip_shape = (1, 3, frames, size, size)
    first_shape = (1, 3, 1, size, size)
    prompt_t = torch.from_numpy(prompt.astype(np.float32))
    np.save(out / "prompt.npy", prompt.astype(np.float32))

    g = torch.Generator().manual_seed(0)
    report = {}

    dit = TokenConcatDiT(wan, lat).eval()
    reference_dit = dit
    if dtype != "float32":
        if check:
            if reference_wan is None:
                import copy

                reference_wan = copy.deepcopy(wan).float()
            reference_dit = TokenConcatDiT(reference_wan, lat).eval()
        dit = CastIO(dit, getattr(torch, dtype)).eval()
    x = torch.randn(x_shape, generator=g)
    y = torch.randn(x_shape, generator=g)
    ts, fts = torch.tensor([700.0]), torch.tensor([200.0])
    names = ["x", "y", "timestep", "first_timestep", "context"]
    print("exporting dit.onnx")
    export(dit, (x, y, ts, fts, prompt_t), names, ["velocity"], out / "dit.onnx", external)
    print(f"  exported dit.onnx ({peak_rss()})")
    refs = {}
    if check:
        with torch.no_grad():
            want = reference_dit(x, y, ts, fts, prompt_t)
        # Against the float32 model: what the narrower weights cost.
        tol = 1e-3 if dtype == "float32" else 3e-2
        report["dit"] = ort_check(out / "dit.onnx", names, (x, y, ts, fts, prompt_t), want, tol)
        refs.update(dit_x=x, dit_y=y, dit_timestep=ts, dit_first_timestep=fts, dit_velocity=want)

    enc, dec = Encode(vae, mean, std), Decode(vae, mean, std)
    clip = torch.rand(clip_shape, generator=g) * 2 - 1
    first = torch.rand(first_shape, generator=g) * 2 - 1
    z = torch.randn(x_shape, generator=g)
    for fname, mod, arg, iname, oname in (
        ("encoder.onnx", enc, clip, "video", "latents"),
        ("first_frame_encoder.onnx", enc, first, "image", "latent"),
        ("decoder.onnx", dec, z, "latents", "video"),
    ):
        print(f"exporting {fname}")
        export(mod, (arg,), [iname], [oname], out / fname, external)
        if check:
            with torch.no_grad():
                want = mod(arg)
            report[fname[:-5]] = ort_check(out / fname, [iname], (arg,), want)
            if fname == "first_frame_encoder.onnx":
                refs.update(first_image=arg, first_latent=want)
    if refs and reference:
        # PyTorch's outputs on fixed inputs, for the Rust side to check that it
        # feeds and reads the graphs the way they were meant (order, layout).
        np.savez_compressed(out / "reference.npz", **{k: v.numpy() for k, v in refs.items()})

    manifest = {
        "format": FORMAT,
        "description": notes.pop("description"),
        "video": {"width": size, "height": size, "frames": frames},
        "latent": {"channels": c, "frames": lf, "height": lh, "width": lw},
        "scheduler": {"steps": 50, "shift": 5.0, "first_frame_offset": 500.0, "cfg": 3.0},
        "prompt": {"file": "prompt.npy", "shape": list(prompt.shape), "dtype": "float32"},
        "graphs": {
            "velocity": {
                "file": "dit.onnx",
                "inputs": [spec("x", x_shape), spec("y", x_shape), spec("timestep", [1]),
                           spec("first_timestep", [1]), spec("context", prompt.shape)],
                "outputs": [spec("velocity", x_shape)],
            },
            "encoder": {"file": "encoder.onnx", "inputs": [spec("video", clip_shape)],
                        "outputs": [spec("latents", x_shape)]},
            "first_frame_encoder": {"file": "first_frame_encoder.onnx",
                                    "inputs": [spec("image", first_shape)],
                                    "outputs": [spec("latent", (1, c, 1, lh, lw))]},
            "decoder": {"file": "decoder.onnx", "inputs": [spec("latents", x_shape)],
                        "outputs": [spec("video", clip_shape)]},
        },
        "export": dict(notes, check_relative_errors=report),
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(f"wrote {out / 'manifest.json'}")


def tiny(out: Path):
    torch.manual_seed(0)
    wan = WanModel(**TINY).eval()
    # Non-trivial modulation and head weights so every path matters.
    for p in wan.parameters():
        if p.ndim == 1:
            with torch.no_grad():
                p.add_(0.05 * torch.randn_like(p))
    lora = random_lora(wan, rank=4, seed=1)
    merged = merge_lora(wan, lora, alpha_over_rank=1.0)
    print(f"merged {merged} random LoRA matrices")
    size, frames, text_len = 64, 49, 16
    lat = (16, (frames - 1) // 4 + 1, size // 8, size // 8)
    check_against_diffsynth(wan, lat, text_len)
    vae = VideoVAE_(dim=4, z_dim=16, dim_mult=[1, 2, 4, 4], num_res_blocks=1,
                    attn_scales=[], temperal_downsample=[False, True, True]).eval()
    ref = WanVideoVAE()
    g = torch.Generator().manual_seed(2)
    prompt = (torch.randn(1, text_len, TINY["text_dim"], generator=g) * 0.5).numpy()
    prompt[:, text_len // 2:] = 0.0  # zero past the prompt's tokens, like the T5 embedding
    notes = {
        "description": "tiny randomly initialised Wan for tests: not a trained model",
        "command": "python generator-native/export/export_wan.py --tiny generator-native/tests/fixtures/tiny",
        "dit": {k: (list(v) if isinstance(v, tuple) else v) for k, v in TINY.items()},
        "vae": {"dim": 4, "num_res_blocks": 1},
        "lora": {"rank": 4, "matrices": merged},
        "torch": torch.__version__,
    }
    build(out, wan, vae, ref.mean, ref.std, prompt, size, frames, True, False, notes,
          reference=True)


def safetensors_files(path: Path) -> list:
    files = sorted(path.glob("*.safetensors"))
    if not files:
        raise SystemExit(f"{path}: no *.safetensors files (the Wan2.1-T2V-14B DiT shards)")
    return files


def read_safetensors(file: Path):
    """(name, tensor) for each tensor of `file`, one at a time, read with
    pread(2) where safetensors has it (>= 0.8), so that the shard's pages do
    not stay mapped into this process as the mmap default leaves them."""
    from safetensors import safe_open

    try:
        f = safe_open(str(file), framework="pt", backend="pread")
    except TypeError:  # an older safetensors: mmap only
        f = safe_open(str(file), framework="pt")
    with f:
        for key in f.keys():
            yield key, f.get_tensor(key)


def peak_rss() -> str:
    import resource

    return f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB"


def release_freed_memory_promptly():
    """Has glibc's malloc serve every block of 1 MiB or more with its own
    mmap, returned to the system when freed. Otherwise the float32
    temporaries of `load_dit`, freed between the parameters that outlive
    them, stay in malloc's heap: measured, 0.5 GB held for a 1.1 GB model
    (--config mid). No-op where the C library is not glibc."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 1 << 20)  # M_MMAP_THRESHOLD (fixed, so not raised on free)
    except (OSError, AttributeError):
        pass


def load_dit(wan_dir: Path, cfg: dict, lora: dict, alpha_over_rank: float, dtype: torch.dtype):
    """The DiT of `cfg` from the shards in `wan_dir` with `lora` merged, its
    parameters in `dtype`; returns (model, merged LoRA matrices).

    Built on the meta device and filled tensor by tensor, so that at no time
    is more than the model in `dtype` plus one tensor (in float32) held: each
    weight is read, widened to float32, given its LoRA delta (computed in
    float32), and narrowed to `dtype`. These are the operations, and so the
    values, of loading into a float32 model, merging, and casting it to
    `dtype` (CastIO) in one piece. `lora` is consumed (emptied)."""
    with torch.device("meta"):
        wan = WanModel(**cfg)
    # RoPE tables are plain attributes computed in __init__: meta there too.
    wan.freqs = precompute_freqs_cis_3d(wan.dim // wan.blocks[0].num_heads)
    shapes = {k: p.shape for k, p in wan.named_parameters()}
    pairs = lora_pairs(lora)
    lora.clear()
    for name, (base, _, _) in pairs.items():
        if name not in shapes:
            raise SystemExit(f"LoRA: no weight {name} in the model for adapter {base}")
    unexpected, merged = [], 0
    for file in safetensors_files(wan_dir):
        for key, t in read_safetensors(file):
            name = key.removeprefix("model.")
            if name not in shapes:
                unexpected.append(key)
                continue
            if t.shape != shapes[name]:
                raise SystemExit(f"{file}: {key} has shape {tuple(t.shape)}, the model {tuple(shapes[name])}")
            w = t.to(torch.float32)
            del t
            if name in pairs:
                base, a, b = pairs.pop(name)
                w = w.add_(lora_delta(base, a, b, w.shape, alpha_over_rank))
                merged += 1
            w = w.to(dtype)
            mod, _, leaf = name.rpartition(".")
            setattr(wan.get_submodule(mod), leaf, nn.Parameter(w, requires_grad=False))
            del w
    missing = [k for k, p in wan.named_parameters() if p.is_meta]
    if missing:
        raise SystemExit(f"{wan_dir}: {len(missing)} DiT weights missing, e.g. {missing[:3]}")
    if unexpected:
        print(f"warning: {len(unexpected)} unused weights, e.g. {unexpected[:3]}", file=sys.stderr)
    return wan.eval(), merged


# What `--config` selects for the real path: DiT config, VAE width and
# residual blocks, frame side. `tiny` exists to run this path on synthetic
# checkpoints (smoke_real_path.py), `mid` to measure its memory there
# (smoke_real_path.py --config mid); `14b` is the ProxyPose model.
CONFIGS = {
    "14b": (WAN_14B, 96, 2, 512),
    "mid": (MID, 4, 1, 64),
    "tiny": (TINY, 4, 1, 64),
}


def real(args):
    from safetensors.torch import load_file

    wan_dir = Path(args.wan)
    dit_cfg, vae_dim, vae_blocks, size = CONFIGS[args.config]
    scale = args.lora_alpha / args.lora_rank
    dtype = getattr(torch, args.dtype)
    release_freed_memory_promptly()
    # DiffSynth's latent normalisation comes with a full-size VAE (0.5 GB in
    # float32): taken before the DiT is loaded, and the VAE let go.
    ref = WanVideoVAE()
    mean, std = ref.mean, ref.std
    del ref
    # The DiT in the graph's dtype, and with --check a float32 one as well to
    # check the graph against (for 14B parameters, 56 GB more).
    wan, merged = load_dit(wan_dir, dit_cfg, load_file(args.lora), scale, dtype)
    reference = None
    if args.check and dtype != torch.float32:
        reference, _ = load_dit(wan_dir, dit_cfg, load_file(args.lora), scale, torch.float32)
    print(f"merged {merged} LoRA matrices from {args.lora} ({peak_rss()})")
    vae_file = wan_dir / "Wan2.1_VAE.pth"
    if not vae_file.is_file():
        raise SystemExit(f"{vae_file}: missing (the Wan 2.1 VAE weights)")
    vae = VideoVAE_(dim=vae_dim, z_dim=16, dim_mult=[1, 2, 4, 4], num_res_blocks=vae_blocks,
                    attn_scales=[], temperal_downsample=[False, True, True])
    vsd = torch.load(vae_file, map_location="cpu", weights_only=True)
    # The released checkpoint may wrap the weights in "model_state".
    vsd = vsd.get("model_state", vsd)
    vsd = {k.removeprefix("model."): v for k, v in vsd.items()}
    vae.load_state_dict(vsd)
    if args.prompt_embedding:
        prompt = np.load(args.prompt_embedding).astype(np.float32)
    else:
        prompt = t5_embedding(args.t5, args.tokenizer)
    if prompt.ndim == 2:
        prompt = prompt[None]
    notes = {
        "description": ("Wan2.1-T2V-14B with the ProxyPose LoRA merged" if args.config == "14b"
                        else f"--config {args.config} export of {wan_dir} with {args.lora} merged"),
        "command": " ".join(sys.argv),
        "lora": {"file": os.path.basename(args.lora), "matrices": merged},
        "torch": torch.__version__,
    }
    want = (1, dit_cfg["text_dim"])
    if prompt.ndim != 3 or prompt.shape[0] != 1 or prompt.shape[2] != want[1]:
        raise SystemExit(f"prompt embedding has shape {prompt.shape}, expected [1, L, {want[1]}]")
    notes["dit_dtype"] = args.dtype
    build(Path(args.out), wan, vae.eval(), mean, std, prompt,
          size, 49, args.check, args.config != "tiny", notes, dtype=args.dtype,
          reference_wan=reference)
    print(f"done ({peak_rss()})")


def t5_embedding(t5_path, tokenizer_dir):
    """The fixed prompt through Wan's umt5-xxl encoder: [1, 512, 4096], zero
    past the prompt's tokens (as Wan's prompter pads)."""
    from diffsynth.models.wan_video_text_encoder import WanTextEncoder
    from transformers import AutoTokenizer

    if not (t5_path and tokenizer_dir):
        raise SystemExit("give --prompt-embedding, or both --t5 and --tokenizer")
    enc = WanTextEncoder()
    enc.load_state_dict(torch.load(t5_path, map_location="cpu"))
    tok = AutoTokenizer.from_pretrained(tokenizer_dir)
    ids = tok(PROMPT, padding="max_length", max_length=512, truncation=True,
              add_special_tokens=True, return_tensors="pt")
    with torch.no_grad():
        e = enc(ids.input_ids, ids.attention_mask)
    n = int(ids.attention_mask.sum())
    e[:, n:] = 0
    return e.float().numpy()


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", help="folder to write (manifest.json, *.onnx, prompt.npy)")
    p.add_argument("--tiny", action="store_true", help="random tiny Wan for tests")
    p.add_argument("--wan", help="folder with the Wan2.1-T2V-14B DiT shards and Wan2.1_VAE.pth")
    p.add_argument("--lora", help="the ProxyPose LoRA (.safetensors)")
    p.add_argument("--lora-rank", type=float, default=64.0,
                   help="with --lora-alpha, the loader's scale alpha / rank for every adapter "
                        "(default 64 / 64 = 1, DiffSynth's load_lora(alpha=1.0) of the released "
                        "configuration); a file's own .alpha keys scale their adapters by "
                        "alpha / rank on top, as DiffSynth does")
    p.add_argument("--lora-alpha", type=float, default=64.0, help="see --lora-rank")
    p.add_argument("--prompt-embedding", help="precomputed T5 embedding of the prompt (.npy)")
    p.add_argument("--t5", help="models_t5_umt5-xxl-enc-bf16.pth, to compute the embedding")
    p.add_argument("--tokenizer", help="the umt5-xxl tokenizer folder")
    p.add_argument("--check", action="store_true", help="also compare ONNX Runtime with PyTorch (real mode)")
    p.add_argument("--dtype", choices=["float32", "float16", "bfloat16"], default="float16",
                   help="DiT weights for --wan (inputs and outputs stay float32); default float16")
    p.add_argument("--config", choices=sorted(CONFIGS), default="14b",
                   help="model size for --wan (tiny, mid: synthetic checkpoints of smoke_real_path.py)")
    a = p.parse_args()
    torch.set_grad_enabled(False)
    # The VAE keeps its causal-convolution cache in plain attributes; the
    # exporter warns about each, and the unrolled graph is what is wanted.
    warnings.filterwarnings("ignore", message="The tensor attributes")
    if a.tiny:
        tiny(Path(a.out))
    else:
        if not (a.wan and a.lora):
            p.error("--wan and --lora are required without --tiny")
        real(a)


if __name__ == "__main__":
    main()
