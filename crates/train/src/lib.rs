//! Training the pose-aware Siamese network (`DESIGN.md` §5): a recipe
//! ([`config`]), examples drawn from the synthetic city ([`pairs`]) or a VIGOR dataset ([`vigor`]), the soft-margin triplet and
//! trinomial losses ([`loss`]), Fancy PCA colour augmentation
//! ([`fancy_pca`]) and one optimization step ([`step`]).

pub mod augment;
pub mod checkpoint;
pub mod config;
pub mod ema;
pub mod eval;
pub mod fancy_pca;
pub mod loss;
pub mod mining;
pub mod pairs;
mod plan;
pub mod sampling;
pub mod step;
pub mod trainer;
pub mod vigor;
