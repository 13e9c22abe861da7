"""Type stubs of the compiled module (crates/py/src)."""

from os import PathLike
from typing import Callable, Dict, List, Literal, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

Image = npt.NDArray[np.uint8]  # (height, width, 3)
Odometry = Union[Tuple[float, float], Dict[str, float]]

class Model:
    """A model file: the pose-aware Siamese network with its stored σ."""

    @staticmethod
    def load(path: Union[str, PathLike]) -> "Model": ...
    @property
    def hash(self) -> str: ...
    @property
    def ground_size(self) -> Tuple[int, int]:
        """(height, width) of the ground view the network takes."""
    @property
    def tile_size(self) -> Tuple[int, int]:
        """(height, width) of the satellite tile the network takes."""
    @property
    def tile_side(self) -> float:
        """The side of the model's database tiles, metres (as its file records)."""
    @property
    def tile_stride(self) -> float:
        """Metres between the model's database tile centres."""
    @property
    def similarity_sigma(self) -> Optional[float]: ...
    def ground_descriptor(self, image: Image) -> npt.NDArray[np.float32]:
        """The frame's descriptor at pose u = 0 (length D)."""
    def tile_descriptors(
        self, images: Union[List[Image], npt.NDArray[np.uint8]]
    ) -> npt.NDArray[np.float32]:
        """Unit descriptors (N, D) of satellite tiles (a list of images or
        one (N, H, W, 3) array), as a database stores them."""
    def similarity(
        self,
        image: Image,
        tile_descriptor: npt.NDArray[np.float32],
        offset: Tuple[float, float],
        heading_deg: float,
    ) -> float:
        """Cosine similarity of a frame at `offset` (east, north fractions
        of the tile side, -0.5…0.5) and heading with a tile descriptor,
        through the exact shortcut."""

class Database:
    """A tile database (`rewag build-db`, `build_db`), memory-mapped."""

    @staticmethod
    def open(path: Union[str, PathLike]) -> "Database": ...
    def __len__(self) -> int: ...
    @property
    def bounds(self) -> Tuple[float, float, float, float]:
        """(west, south, east, north) edges, metres from the origin."""
    @property
    def origin(self) -> Tuple[float, float]:
        """(lat, lon) of the origin of the database's metres."""
    @property
    def turns(self) -> int:
        """Descriptors per tile: the model's heading bins, 1 if north-up."""
    @property
    def tile_side(self) -> float:
        """The side of each tile's image, metres (an offset's unit)."""
    @property
    def tile_stride(self) -> float:
        """Metres between tile centres (less than the side: overlapping)."""
    @property
    def descriptors(self) -> npt.NDArray[np.float32]:
        """Every tile's descriptor (tiles, D), in grid order (a copy)."""
    def locate(
        self, east: float, north: float
    ) -> Optional[Tuple[int, Tuple[float, float]]]:
        """(tile index, (dx, dy) offset in tile sides), or None outside."""
    def latlon(self, east: float, north: float) -> Tuple[float, float]: ...
    def enu(self, lat: float, lon: float) -> Tuple[float, float]: ...

class Estimate:
    """The filter's belief after a frame."""

    frame: int
    t: float
    lat: float
    lon: float
    east: float
    north: float
    spread: float
    ess: float
    heading: Optional[float]
    heading_spread: Optional[float]
    converged: bool  # spread below 60 m (the paper's tile side)

class Localizer:
    """A running localization; `step` one frame at a time."""

    def __init__(
        self,
        model: Model,
        db: Database,
        prior: Union[Tuple[float, float, float], Literal["uniform"]],
        particles: Optional[int] = None,
        seed: int = 1,
        compass: Union[None, Literal["trusted", "none"], float] = None,
        mount_yaw_deg: float = 0.0,
        similarity_sigma: Optional[float] = None,
        heading_noise_deg: float = 1.0,
    ) -> None: ...
    def step(
        self,
        image: Image,
        odometry: Optional[Odometry] = None,
        heading: Optional[float] = None,
        t: Optional[float] = None,
    ) -> Estimate:
        """Predict with `odometry` ((east, north) m, or {"forward", "left",
        "yaw_deg"}), weigh by `image`; `heading` the compass camera heading
        in degrees. Releases the GIL."""
    def particles(self) -> Dict[str, npt.NDArray[np.float64]]:
        """{"east", "north", "weight"} and "heading" when per particle."""

class City:
    """A synthetic city; the same arguments give the CLI's `--city` city."""

    def __init__(
        self, seed: int, style: Literal["grid", "organic"] = "grid", size_km: float = 3.0
    ) -> None: ...
    def render_view(
        self,
        east: float,
        north: float,
        heading_deg: float,
        fov_deg: float = 90.0,
        width: int = 64,
        height: int = 32,
        condition: Literal["sunny", "overcast", "dusk"] = "sunny",
    ) -> Image: ...
    def render_tile(
        self,
        east: float,
        north: float,
        side_m: float = 60.0,
        px: int = 64,
        condition: Literal["sunny", "overcast", "dusk"] = "sunny",
    ) -> Image:
        """The overhead image of a `side_m` square centred at (east, north)."""
    def drive(
        self, seed: int, frames: int, spacing: float = 30.0, mount_yaw_deg: float = 0.0
    ) -> List[Dict[str, object]]: ...

def build_db(
    model: Model,
    city: City,
    out: Union[str, PathLike],
    progress: Optional[Callable[[int, int], object]] = None,
    batch: int = 64,
    tile_stride: Optional[float] = None,
) -> Database:
    """Every tile of `city` into a database file; releases the GIL.

    The tiles are the side the model was trained on (120 m for the shipped
    one); `tile_stride` metres between tile centres (default the model's:
    60 for the shipped one); 30 centres them closer, which
    `compass="none"` localization converges sooner on."""

def run(
    experiment: Literal["c1", "c3", "boston", "kitti", "pose", "resampling", "fancy-pca"],
    model: Model,
    runs: int = 3,
    out: Union[str, PathLike] = "out/eval",
    particles: Optional[int] = None,
    similarity_sigma: Optional[float] = None,
    no_compass: bool = False,
    compass_sigma: Optional[float] = None,
    nopose_model: Optional[Model] = None,
    heading_model: Optional[Model] = None,
    no_pca_model: Optional[Model] = None,
    on_drive: Optional[Callable[[str, Dict[str, object]], object]] = None,
) -> List[Dict[str, object]]:
    """One of the paper's experiments, as `rewag eval` (exposed as
    `rewag.eval.run`): one dict per arm with `name`, `sigma`, `mean` and
    `drives`. Releases the GIL."""
