//! Localization end to end (`DESIGN.md` §1, §4, §8): each camera frame goes
//! once through the network's ground branch; every particle is then scored
//! against its tile's descriptor in the database through the exact
//! shortcut ([`TileMeasurement`]), and the particle filter fuses the
//! scores with odometry ([`Localizer`]). [`output`] writes the track and
//! per-step table; [`figures`] draws the paper's plots.

pub mod figures;
mod localizer;
mod measurement;
pub mod output;

pub use localizer::LocalizeError;
pub use localizer::{
    Compass, FrameInput, Localizer, LocalizerConfig, StepRecord, Timing, PAPER_PARTICLES,
};
pub use measurement::{no_information, Buffers, TileMeasurement};
