"""rewag: localize a vehicle without GPS by matching camera frames against
satellite imagery, fused over time by a particle filter (ReWAG / ReWAG*).

The classes wrap the Rust library of the same names (see the README's
"Python" section); images are (height, width, 3) uint8 numpy arrays,
positions metres east/north of a database's origin or WGS84 lat/lon,
headings degrees clockwise from north.
"""

from ._rewag import City, Database, Estimate, Localizer, Model, build_db
from . import eval, world

__all__ = ["City", "Database", "Estimate", "Localizer", "Model", "build_db", "eval", "world"]
