use thiserror::Error;

/// What can be wrong with a geometric input.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeoError {
    #[error("latitude {0}° is outside [-90°, 90°] (or not a number)")]
    Latitude(f64),
    #[error("longitude {0}° is outside [-180°, 180°] (or not a number)")]
    Longitude(f64),
    #[error("latitude {0}° is beyond Web Mercator's ±85.0511°")]
    MercatorLatitude(f64),
    #[error("{what} must be a positive finite number of metres, got {value}")]
    Length { what: &'static str, value: f64 },
    #[error("zoom {0} is out of range (0..=30)")]
    Zoom(u32),
    #[error(
        "bounding box is empty or inverted: south {south}, west {west}, north {north}, east {east}"
    )]
    BoundingBox {
        south: f64,
        west: f64,
        north: f64,
        east: f64,
    },
    #[error("a grid of {cols} × {rows} tiles is too large (at most {max} tiles)")]
    GridTooLarge { cols: u64, rows: u64, max: u64 },
    #[error("tile stride {stride} m exceeds the tile side {side} m: the tiles would leave gaps")]
    Stride { stride: f64, side: f64 },
    #[error("tiles of {asked} m: the model was trained on tiles of {trained} m, and its scores of tiles of another side mean nothing (leave the tile side out)")]
    OtherTileSide { asked: f64, trained: f64 },
}
