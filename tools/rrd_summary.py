"""Summarize a Rerun recording (.rrd) as JSON: each entity path with the
`frame` timeline values it was logged at. Needs the Rerun SDK
(`pip install rerun-sdk==0.36.3`); used by crates/cli/tests/rerun.rs.

    python tools/rrd_summary.py run.rrd
"""

import json
import sys

from rerun.experimental import RrdReader


def summary(path):
    frames = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static or "frame" not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        values = batch.column(batch.schema.get_field_index("frame")).to_pylist()
        frames.setdefault(chunk.entity_path, set()).update(v for v in values if v is not None)
    return {path: sorted(v) for path, v in sorted(frames.items())}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: rrd_summary.py FILE.rrd")
    print(json.dumps(summary(sys.argv[1])))
