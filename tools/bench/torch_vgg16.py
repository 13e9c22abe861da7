#!/usr/bin/env python3
"""PyTorch's VGG-16 feature stack (13 3x3 convolutions with ReLU, four
2x2 max-pools, one after each block, as rewag's `Backbone::Vgg16`) on one
image, inference: the peer of `cargo bench -p rewag-net --bench net --
backbone/vgg16`. Optional; never run in CI.

    /tmp/torch/bin/python tools/bench/torch_vgg16.py [--size 320 160] [--threads 2]
"""
import argparse
import statistics
import time

import torch

from torch_step import backbone

VGG16 = [{"conv": 64}, {"conv": 64}, "pool", {"conv": 128}, {"conv": 128}, "pool",
         {"conv": 256}, {"conv": 256}, {"conv": 256}, "pool",
         {"conv": 512}, {"conv": 512}, {"conv": 512}, "pool",
         {"conv": 512}, {"conv": 512}, {"conv": 512}, "pool"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, nargs=2, default=[320, 160], metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    net, _ = backbone(VGG16)
    x = torch.randn(1, 3, *args.size)
    times = []
    with torch.inference_mode():
        net(x)
        for _ in range(args.runs):
            t = time.perf_counter()
            net(x)
            times.append((time.perf_counter() - t) * 1e3)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads: VGG-16 features on "
          f"1x3x{args.size[0]}x{args.size[1]}: median {statistics.median(times):.1f} ms")


if __name__ == "__main__":
    main()
