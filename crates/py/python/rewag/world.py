"""The synthetic world: cities whose street views and satellite tiles
render as numpy arrays, and drives through them (`rewag world`).

    from rewag.world import City
    city = City(7, "grid", 3.0)
    view = city.render_view(0.0, 0.0, heading_deg=90.0)   # (32, 64, 3) uint8
"""

from ._rewag import City

__all__ = ["City"]
