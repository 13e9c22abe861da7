"""How much a model's score of the true tile falls when the heading is wrong
(docs/experiments/no-compass.md, pose-ablation.md).

After `maturin develop` (README, From Python):
    python3 docs/experiments/heading-gap.py MODEL.safetensors [...]
For 200 views of ten drives in the held-out city (organic, seed 303), the
mean of s(true heading) - s(true heading +- d) against the tile centred on
the pose, at offset (0, 0), for d = 15, 30, 60, 90 and 180 degrees.
"""
import sys, numpy as np, rewag
city = rewag.City(303, "organic", 2.0)
frames = []
for seed in range(10):
    frames += city.drive(seed, 20)
for path in sys.argv[1:]:
    m = rewag.Model.load(path)
    h, w = m.ground_size
    th, tw = m.tile_size
    bins = m.heading_bins
    gaps = {d: [] for d in (15, 30, 60, 90, 180)}
    for f in frames:
        e, n, psi = f["east"], f["north"], f["camera_heading"]
        img = city.render_view(e, n, psi, 90.0, w, h)

        def score(heading):
            # the tile centred on the pose: offset (0, 0); with heading bins
            # the turn nearest the heading
            up = None if bins == 0 else (round(heading / (360 / bins)) % bins) * 360 / bins
            tile = m.tile_descriptors([city.render_tile(e, n, m.tile_side, tw, "sunny", up)])[0]
            return m.similarity(img, tile, (0.0, 0.0), heading)

        s0 = score(psi)
        for d in gaps:
            gaps[d].append(s0 - 0.5 * (score(psi + d) + score(psi - d)))
    print(path.split("/")[-1], " ".join(f"{d}°: {np.mean(g):.4f}" for d, g in gaps.items()), f"({len(frames)} views)")
