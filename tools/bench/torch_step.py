#!/usr/bin/env python3
"""A PyTorch replica of one rewag training step, as the anchor of
`rewag bench train` (README, Performance). Optional; never run in CI.

Same shapes, loss and optimizer as `rewag_train::step::optimize` on the
recipe given: both VGG-style backbones (3x3 convolutions with ReLU, 2x2
max-pools), the SAFA heads with the pose appended to the ground branch's
input, each ground view scored against its positive and semi-positive
tiles, its hard negative, the other examples' positives and the anywhere
tiles (each at the best of a 3x3 grid of offsets with
`best_offset_negatives`), the masked soft-margin triplet loss and Adam.
Rendering and mining are not part of it: random images stand in for the
examples, so compare its median with the network part of the Rust step
(tensors + forward + backward + optimizer).

`--scoring direct` runs the ground head once per pose (what rewag did
before it scored training poses through the shortcut); `--scoring
shortcut` (the default) does what rewag does now: the head at the 1 + d
basis poses of each view, g(u) = g0 + G u, one product with all tiles, and
the semi-positive tiles left out of a triplet loss that does not use them.

    python3 -m venv /tmp/torch && /tmp/torch/bin/pip install torch
    /tmp/torch/bin/python tools/bench/torch_step.py --config configs/synthetic-small.toml [--batch 64]
"""
import argparse
import statistics
import time
import tomllib

import torch
import torch.nn.functional as F


def backbone(layers):
    mods, ch = [], 3
    for layer in layers:
        if layer == "pool":
            mods.append(torch.nn.MaxPool2d(2))
        else:
            out = layer["conv"]
            mods += [torch.nn.Conv2d(ch, out, 3, padding=1), torch.nn.ReLU()]
            ch = out
    return torch.nn.Sequential(*mods), ch


class Safa(torch.nn.Module):
    def __init__(self, heads, positions, pose_dim):
        super().__init__()
        p, h = positions, positions // 2
        self.w1 = torch.nn.Parameter(torch.randn(heads, p + pose_dim, h) * 0.005)
        self.b1 = torch.nn.Parameter(torch.full((heads, h), 0.1))
        self.w2 = torch.nn.Parameter(torch.randn(heads, h, p) * 0.005)
        self.b2 = torch.nn.Parameter(torch.full((heads, p), 0.1))

    def forward(self, feats, pose=None):
        """feats [B, C, P], pose [B, N, d] or None -> unit descriptors [B, N, K*C]."""
        b, c, p = feats.shape
        m = feats.max(dim=1).values  # [B, P]
        if pose is None:
            z = m.unsqueeze(1)  # [B, 1, P]
        else:
            n = pose.shape[1]
            z = torch.cat([m.unsqueeze(1).expand(b, n, p), pose], dim=2)
        hidden = torch.einsum("bnz,kzh->bnkh", z, self.w1) + self.b1
        a = torch.einsum("bnkh,khp->bnkp", hidden, self.w2) + self.b2
        g = torch.einsum("bnkp,bcp->bnkc", a, feats).reshape(b, a.shape[1], -1)
        return F.normalize(g, dim=2)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--batch", type=int)
    ap.add_argument("--steps", type=int, default=11)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scoring", choices=["shortcut", "direct"], default="shortcut")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(1)
    with open(args.config, "rb") as f:
        cfg = tomllib.load(f)
    net = cfg["net"]
    b = args.batch or cfg.get("batch", 16)
    anywhere = cfg.get("anywhere_negatives", 0)
    heads = net["heads"]
    pose_dim = {"full": 4, "camera_frame": 4, "heading_only": 2, "none": 0}[net["pose"]]
    k = 9 if cfg.get("best_offset_negatives") and pose_dim == 4 else 1
    layers = net["backbone"]["layers"]
    pools = sum(1 for l in layers if l == "pool")
    sh, sw = net["sat_size"]
    gh, gw = net["ground_size"]
    ps, pg = (sh >> pools) * (sw >> pools), (gh >> pools) * (gw >> pools)

    sat_bb, c = backbone(layers)
    gr_bb, _ = backbone(layers)
    sat_head, gr_head = Safa(heads, ps, 0), Safa(heads, pg, pose_dim)
    params = [*sat_bb.parameters(), *gr_bb.parameters(), *sat_head.parameters(), *gr_head.parameters()]
    opt = torch.optim.Adam(params, lr=cfg.get("learning_rate", 1e-3))
    alpha = cfg.get("triplet_alpha", 10.0)
    tn = b + anywhere
    n_poses = 2 + tn * k
    # Targets of each example's poses: positive, semi-positive, then each
    # tile-level negative k times (hard, the other positives, anywhere).
    targets = []
    for i in range(b):
        negs = [2 * b + i] + [j for j in range(b) if j != i] + [3 * b + j for j in range(anywhere)]
        targets.append([i, b + i] + [t for t in negs for _ in range(k)])
    targets = torch.tensor(targets)  # [B, n_poses]
    valid = torch.ones(b, tn)

    shortcut = args.scoring == "shortcut"
    # Without semi-positive tiles: hard 2B.. -> B.., anywhere 3B.. -> 2B..
    lean = torch.where(targets >= 2 * b, targets - b, torch.where(targets >= b, 0, targets))
    e = 1 + pose_dim
    basis_u = torch.cat([torch.zeros(1, pose_dim), torch.eye(pose_dim)]).expand(b, e, pose_dim)

    def step():
        grounds = torch.randn(b, 3, gh, gw)
        pose = torch.rand(b, n_poses, pose_dim) - 0.5
        feats = gr_bb(grounds).flatten(2)
        if shortcut:
            tiles = torch.randn(2 * b + anywhere, 3, sh, sw)
            sat = sat_head(sat_bb(tiles).flatten(2))[:, 0]  # [T, D]
            # Unnormalized descriptors at the basis poses: g0, g0 + G_r.
            bb = feats.shape[2]
            m = feats.max(dim=1).values
            z = torch.cat([m.unsqueeze(1).expand(b, e, bb), basis_u], dim=2)
            hidden = torch.einsum("bnz,kzh->bnkh", z, gr_head.w1) + gr_head.b1
            a = torch.einsum("bnkh,khp->bnkp", hidden, gr_head.w2) + gr_head.b2
            g = torch.einsum("bnkp,bcp->bnkc", a, feats).reshape(b, e, -1)
            basis = torch.cat([g[:, :1], g[:, 1:] - g[:, :1]], dim=1)  # [B, e, D]
            coef = basis @ sat.T  # [B, e, T]
            gram = basis @ basis.transpose(1, 2)
            ut = torch.cat([torch.ones(b, n_poses, 1), pose], dim=2)  # [B, n, e]
            c = torch.gather(coef, 2, lean[:, None, :].expand(b, e, n_poses))
            num = (c * ut.transpose(1, 2)).sum(1)
            q = ((ut @ gram) * ut).sum(2)
            s = num / q.sqrt().clamp_min(1e-12)
        else:
            tiles = torch.randn(3 * b + anywhere, 3, sh, sw)
            sat = sat_head(sat_bb(tiles).flatten(2))[:, 0]
            g = gr_head(feats, pose if pose_dim else None)  # [B, n, D]
            s = (g * sat[targets]).sum(2)  # [B, n]
        pos = s[:, 0]
        neg = s[:, 2:].reshape(b, tn, k).max(dim=2).values
        loss = (F.softplus(-alpha * (pos[:, None] - neg)) * valid).sum() / valid.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        return loss.item()

    step()  # warm-up
    times = []
    for _ in range(args.steps):
        t = time.perf_counter()
        step()
        times.append((time.perf_counter() - t) * 1e3)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, {args.scoring} scoring: "
        f"batch {b}, {(2 if shortcut else 3) * b + anywhere} tiles {sh}x{sw}, {b} views {gh}x{gw}, "
        f"{n_poses} poses per view: "
        f"median {statistics.median(times):.1f} ms per step (forward, backward, Adam)"
    )


if __name__ == "__main__":
    main()
