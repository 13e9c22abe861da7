//! The Siamese network of ReWAG (`DESIGN.md` §3).
//!
//! Two branches with the same architecture and separate weights turn a
//! satellite tile and a ground image into unit descriptors whose cosine
//! similarity says how well they match: a backbone ([`backbone`], VGG-16 or
//! a small CPU stack, torchvision weight names), then a SAFA head
//! ([`safa`]). The ground branch also takes the pose of the hypothesis
//! being scored, u = (cos ψ, sin ψ, δx, δy) ([`pose::PoseEncoding`]).
//!
//! Scoring many particles per frame does not need the head per particle:
//! the head is affine in u, so one backbone pass plus [`Model::pose_basis`]
//! gives g(u) = g0 + G·u, and [`shortcut::FrameScorer`] scores each
//! particle in O(d²), exactly.
//!
//! ```
//! use rewag_net::{Model, NetConfig, shortcut::FrameScorer};
//! use burn::tensor::{Device, Tensor, Distribution};
//!
//! let device = Device::flex();
//! let mut config = NetConfig::small();
//! config.sat_size = [32, 32];
//! config.ground_size = [32, 16];
//! let model = Model::new(config, &device, 1).unwrap();
//!
//! // One satellite tile, one ground frame (a 90° view).
//! let tile = model.satellite(Tensor::random([1, 3, 32, 32], Distribution::Normal(0.0, 1.0), &device));
//! let frame = model.ground_frame(Tensor::random([1, 3, 32, 16], Distribution::Normal(0.0, 1.0), &device), &[90.0]);
//!
//! // The shortcut and the full head agree on a particle's similarity.
//! let scorer = FrameScorer::new(model.pose_basis(&frame));
//! let s_hat = tile.into_data().convert::<f32>().as_slice::<f32>().unwrap().to_vec();
//! let u = model.config.pose.encode(0.7, 0.1, -0.2);
//! let fast = scorer.similarity(&scorer.tile(&s_hat), u);
//! let direct = model.ground_at_poses(&frame, model.pose_tensor(&[u]));
//! let g = direct.into_data().convert::<f32>().as_slice::<f32>().unwrap().to_vec();
//! let slow: f32 = g.iter().zip(&s_hat).map(|(a, b)| a * b).sum();
//! assert!((fast - slow).abs() < 1e-5);
//! ```

pub mod backbone;
pub mod config;
pub mod conv_block;
mod conv_kernel;
mod model;
pub mod pose;
pub mod preprocess;
pub mod safa;
pub mod shortcut;
pub mod turn;
pub mod weights;

pub use config::{Backbone, ConvInit, Layer, NetConfig, Normalization, PoseEncoding};
pub use model::{GroundFrame, Model, ModelError, Siamese};
