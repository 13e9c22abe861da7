//! Real data for rewag, read exactly as published (`DESIGN.md` §7):
//! VIGOR ([`vigor`]), KITTI raw ([`kitti`]), generic image sequences
//! ([`sequence`]), limited-FOV crops ([`crop`]), and satellite sources
//! behind one interface ([`sources::SatelliteSource`]): a VIGOR tile
//! folder, an XYZ folder, a GeoTIFF ([`geotiff`], pure Rust).
//!
//! Every parser names the file, the line and the field of bad input and
//! never panics on it.

pub mod crop;
mod error;
pub mod geotiff;
pub mod jpeg;
pub mod kitti;
pub mod projection;
pub mod sequence;
pub mod sources;
pub mod vigor;

pub use error::DataError;
