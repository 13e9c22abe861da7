#!/usr/bin/env python3
"""Copies a rewag model file with its tiles described in another number of
turns (`heading_bins` in its `rewag.config`), the weights unchanged.

The weights do not depend on the number of turns: a tile's turns are the
tile branch run on the tile turned, and the ground head is told the heading
left over in the nearest turn. The copy records no content hash (the
config is part of it), so `rewag` loads it unchecked; run `rewag calibrate
--model OUT --write` before localizing with it.

    python3 docs/experiments/set-heading-bins.py IN OUT BINS
"""
import json
import struct
import sys

src, dst, bins = sys.argv[1], sys.argv[2], int(sys.argv[3])
raw = open(src, "rb").read()
n = struct.unpack("<Q", raw[:8])[0]
header = json.loads(raw[8 : 8 + n])
meta = header["__metadata__"]
config = json.loads(meta["rewag.config"])
config["heading_bins"] = bins
meta["rewag.config"] = json.dumps(config, separators=(",", ":"))
meta.pop("rewag.hash", None)
text = json.dumps(header, separators=(",", ":")).encode()
text += b" " * (-len(text) % 8)
open(dst, "wb").write(struct.pack("<Q", len(text)) + text + raw[8 + n :])
