//! The architecture, as a plain serde struct stored in every model file.

use serde::{Deserialize, Serialize};

pub use crate::pose::PoseEncoding;
use crate::turn::{bin_up, in_turn, tile_pose, TilePose};

/// The layers of a backbone: 3×3 convolutions (padding 1, each followed by
/// ReLU) given by their output channels, 2×2 max-pools (stride 2), and
/// instance normalizations with a learned scale and shift per channel.
///
/// A `Norm` acts on the output of the convolution before it, after that
/// convolution's ReLU and pool (they run as one fused block), so in a list
/// it follows the pool when there is one: `conv, pool, norm`. Normalizing
/// each image's feature maps by their own mean and spread removes what a
/// change of light does to a filter's overall response (IBN-Net, Pan et
/// al. 2018); docs/experiments/instance-norm.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layer {
    Conv(usize),
    Pool,
    Norm,
}

/// Which backbone (both have the same interface: image in, C×H×W out).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Backbone {
    /// torchvision's `vgg16().features`: conv1_1 … conv5_3 and five pools.
    Vgg16,
    /// A small stack for CPU-scale training and the embedded default.
    Small { layers: Vec<Layer> },
}

impl Backbone {
    /// The small default: 16-32-64-128 channels, four pools (÷16).
    pub fn small() -> Self {
        use Layer::*;
        Self::Small {
            layers: vec![
                Conv(16),
                Pool,
                Conv(32),
                Pool,
                Conv(64),
                Pool,
                Conv(128),
                Conv(128),
                Pool,
            ],
        }
    }

    pub fn layers(&self) -> Vec<Layer> {
        use Layer::*;
        match self {
            Self::Vgg16 => {
                let mut v = Vec::new();
                for (convs, ch) in [(2, 64), (2, 128), (3, 256), (3, 512), (3, 512)] {
                    v.extend(std::iter::repeat_n(Conv(ch), convs));
                    v.push(Pool);
                }
                v
            }
            Self::Small { layers } => layers.clone(),
        }
    }

    /// Output channels C.
    pub fn channels(&self) -> usize {
        self.layers()
            .iter()
            .rev()
            .find_map(|l| match l {
                Layer::Conv(c) => Some(*c),
                Layer::Pool | Layer::Norm => None,
            })
            .unwrap_or(3)
    }

    /// Floating-point operations (2 per multiply-add) of one forward pass
    /// on an image of [height, width]: the convolutions, which are nearly
    /// all of it (ReLUs and pools are not counted).
    pub fn flops(&self, size: [usize; 2]) -> f64 {
        let [mut h, mut w] = size;
        let (mut ch, mut total) = (3usize, 0.0);
        for l in self.layers() {
            match l {
                Layer::Conv(out) => {
                    total += 2.0 * (h * w * ch * 9 * out) as f64;
                    ch = out;
                }
                Layer::Pool => (h, w) = (h / 2, w / 2),
                Layer::Norm => {}
            }
        }
        total
    }

    /// Spatial reduction factor (2^pools; saturating, for a config not yet
    /// validated).
    pub fn reduction(&self) -> usize {
        let pools = self.layers().iter().filter(|l| **l == Layer::Pool).count();
        1usize.checked_shl(pools as u32).unwrap_or(usize::MAX)
    }
}

/// How RGB pixels become network input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Normalization {
    /// torchvision: RGB in [0, 1], minus (0.485, 0.456, 0.406), over (0.229, 0.224, 0.225).
    #[default]
    ImageNet,
    /// VIGOR/SAFA (Caffe VGG): BGR order, 0–255, minus (103.939, 116.779, 123.68).
    VigorBgr,
    /// Each channel of each image minus its own mean, over its own standard
    /// deviation: a global change of exposure, contrast or colour cast (dusk's
    /// red, overcast's grey) leaves the input unchanged, so a model trained
    /// in sunlight need not learn that invariance from augmentation alone.
    PerImage,
}

/// How a fresh model's convolution weights are drawn (biases start at 0
/// with `He`). Not part of the architecture: a model file does not record it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ConvInit {
    /// PyTorch's default: weights and biases uniform in ±1/√fan_in, which
    /// shrinks the signal about √6-fold per ReLU layer.
    #[default]
    Torch,
    /// He et al. (2015): weights normal with σ = √(2/fan_in), which keeps
    /// the signal's scale through ReLU layers, so a deep stack trained from
    /// scratch starts learning at once.
    He,
}

/// The whole architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    pub backbone: Backbone,
    /// SAFA heads K.
    pub heads: usize,
    pub pose: PoseEncoding,
    /// Satellite input [height, width].
    pub sat_size: [usize; 2],
    /// Ground input [height, width].
    pub ground_size: [usize; 2],
    pub normalization: Normalization,
    /// 0: tiles north-up, as the paper's. N > 0: each tile is described
    /// N times, turned so that one of N evenly spaced headings faces up,
    /// and a pose is scored against the turn nearest its heading, told
    /// only the rest of the heading and the offset in the turned tile
    /// ([`Self::tile_pose`]). (Left out of the serialized config when 0,
    /// so that models without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_zero")]
    pub heading_bins: usize,
    /// 0: the tile branch sees each (turned) tile as it is. A > 0, with
    /// heading bins: it sees the sector in front of the tile's centre, A
    /// degrees either side of the heading facing up, out to the tile's
    /// edge, resampled to `sat_size` with the bearing across the columns
    /// and the distance up the rows, far at the top — the layout of a
    /// ground view ([`crate::preprocess::sector`]). (Left out of the
    /// serialized config when 0, so that models without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub tile_sector_deg: f64,
    /// 0: every ground view is stretched to `ground_size`, whatever its
    /// FOV. C > 0: a view is laid out on the image of a camera with the
    /// same heading and focal length and a C° FOV (a narrower view shrunk
    /// and centred, a wider one cut to C°), so that a pixel looks in the
    /// same direction at every FOV ([`crate::preprocess::canvas`]). Every
    /// view must then come with its FOV, and be a pinhole view (a VIGOR
    /// panorama's equirectangular crop is one only approximately;
    /// docs/experiments/ground-canvas.md). (Left out of the serialized config
    /// when 0, so that models without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub ground_canvas_deg: f64,
    /// Test-time mirroring: a view and a tile are each also described
    /// mirrored left to right, and the descriptor is the two halves end to
    /// end, so a score is the mean of the two matches' (the pose mirrored
    /// too, which keeps the descriptor affine in it: DESIGN.md §3's
    /// shortcut holds; docs/experiments/mirror.md). Twice the descriptor
    /// and a frame's backbone passes. How the weights are used, not how
    /// they are trained: training, mining and validation see the plain
    /// model. (Left out of the serialized config when off, so that models
    /// without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_false")]
    pub mirror: bool,
    /// Test-time central crop: 0, off; r in (0, 1): a view is also
    /// described by its central r × r part (a narrower view of the same
    /// heading, the FOV of tan(FOV/2)·r), and the two descriptors before
    /// normalization are summed, so the descriptor keeps its length and
    /// stays affine in the pose (DESIGN.md §3's shortcut holds). Tiles are
    /// described as before, though the hash changes, so a database must be
    /// built again. One more backbone pass a frame (two when mirrored).
    /// How the weights are used, not how they are trained; measured not to
    /// pay (docs/experiments/central-crop.md). (Left out of the serialized
    /// config when 0, so that models without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub ground_crop: f64,
    /// Turn blending: a pose is scored against the two turns of its tile
    /// either side of its heading, and its score is their linear
    /// interpolation over heading ([`crate::turn::bracketing_poses`]), so
    /// that it changes continuously as the heading crosses a bin's edge
    /// (docs/experiments/turn-blend.md). Needs heading bins. Twice the
    /// shortcut's work per particle; the descriptors, the backbone passes
    /// and the tiles stay as they are (the hash changes, so a database
    /// must be built again). How the weights are used, not how they are
    /// trained. (Left out of the serialized config when off, so that models
    /// without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_false")]
    pub turn_blend: bool,
    /// Test-time tone curve: 0, off; γ > 0: each view's values v in [0, 1]
    /// become v^γ before the network sees it ([`crate::preprocess::tone`]).
    /// γ < 1 lifts the dark parts, where a dusk frame's ground and shadowed
    /// facades lie, and leaves bright ones nearly as they were
    /// (docs/experiments/tone-curve.md). The tiles, the backbone passes and
    /// the shortcut are as before (the hash changes, so a database must be
    /// built again). How the weights are used, not how they are trained.
    /// (Left out of the serialized config when 0, so that models without
    /// it keep their hash.)
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub ground_gamma: f64,
    /// The ground head told the camera's FOV: its attention takes
    /// [`Self::fov_code`] beside the channel maximum m, so a head can
    /// look at other columns of a narrower view. The FOV is the same for
    /// every particle of a frame, so it joins g0 and the shortcut stays
    /// exact (DESIGN.md §3). Every view must then come with its FOV.
    /// (Left out of the serialized config when off, so that models
    /// without it keep their hash.)
    #[serde(default, skip_serializing_if = "is_false")]
    pub fov_input: bool,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

impl NetConfig {
    /// How many descriptors each tile has: one per heading bin (one when
    /// the tiles are north-up).
    pub fn turns(&self) -> usize {
        self.heading_bins.max(1)
    }

    /// The heading (radians) facing up in each turn of a tile, in row order:
    /// empty when the tiles are north-up.
    pub fn turn_ups(&self) -> Vec<f64> {
        let n = self.heading_bins;
        (0..n).map(|k| bin_up(k, n)).collect()
    }

    /// The pose (heading ψ radians clockwise from north, normalized in-tile
    /// offset δ east/north) in the frame of the tile's turn nearest ψ: the
    /// turn, ψ − its up heading (within half a bin), and δ rotated into the
    /// turned tile's right and up. North-up tiles: turn 0 and the pose as given.
    pub fn tile_pose(&self, heading: f64, dx: f64, dy: f64) -> TilePose {
        tile_pose(self.heading_bins, heading, dx, dy)
    }

    /// u of a pose scored against a tile turned so that `up` faces its top
    /// (None: north-up), whether or not `up` is the pose's nearest bin.
    pub fn encode_in(&self, up: Option<f64>, heading: f64, dx: f64, dy: f64) -> [f32; 4] {
        match up {
            None => self.pose.encode(heading as f32, dx as f32, dy as f32),
            Some(up) => {
                let (h, x, y) = in_turn(up, heading, dx, dy);
                self.pose.encode(h, x, y)
            }
        }
    }

    /// u of a pose for the turned tile it is scored against
    /// ([`Self::tile_pose`]), with the turn.
    pub fn encode_pose(&self, heading: f64, dx: f64, dy: f64) -> (usize, [f32; 4]) {
        let t = self.tile_pose(heading, dx, dy);
        (t.bin, self.pose.encode(t.heading, t.dx, t.dy))
    }

    /// VIGOR's architecture: VGG-16, 8 heads, 320×320 tiles, 90° crops of 320×160.
    pub fn vigor() -> Self {
        Self {
            backbone: Backbone::Vgg16,
            heads: 8,
            pose: PoseEncoding::Full,
            sat_size: [320, 320],
            ground_size: [320, 160],
            normalization: Normalization::ImageNet,
            heading_bins: 0,
            tile_sector_deg: 0.0,
            ground_canvas_deg: 0.0,
            mirror: false,
            ground_crop: 0.0,
            turn_blend: false,
            ground_gamma: 0.0,
            fov_input: false,
        }
    }

    /// The small CPU model: 128×128 tiles, 128×64 ground views, the rest
    /// as [`Self::vigor`].
    pub fn small() -> Self {
        Self {
            backbone: Backbone::small(),
            sat_size: [128, 128],
            ground_size: [128, 64],
            ..Self::vigor()
        }
    }

    /// The smallest sensible architecture (two 3×3 convolutions, two SAFA
    /// heads, 32×32 tiles, 32×16 ground views): for tests and examples,
    /// where the numbers matter and the accuracy does not.
    pub fn tiny() -> Self {
        Self {
            backbone: Backbone::Small {
                layers: vec![Layer::Conv(4), Layer::Pool, Layer::Conv(8), Layer::Pool],
            },
            heads: 2,
            pose: PoseEncoding::Full,
            sat_size: [32, 32],
            ground_size: [16, 32],
            normalization: Normalization::ImageNet,
            heading_bins: 0,
            tile_sector_deg: 0.0,
            ground_canvas_deg: 0.0,
            mirror: false,
            ground_crop: 0.0,
            turn_blend: false,
            ground_gamma: 0.0,
            fov_input: false,
        }
    }

    /// The side (pixels) of the square tiles the model describes:
    /// `sat_size`'s width, which is also its input's with a tile sector
    /// ([`Self::tile_sector_deg`]: the input is the sector resampled).
    pub fn tile_px(&self) -> u32 {
        self.sat_size[1] as u32
    }

    /// Feature-map positions P of the satellite and ground branches.
    pub fn positions(&self) -> (usize, usize) {
        let r = self.backbone.reduction();
        (
            self.sat_size[0] / r * (self.sat_size[1] / r),
            self.ground_size[0] / r * (self.ground_size[1] / r),
        )
    }

    /// Floating-point operations of one SAFA head pass (attention and
    /// pooling, all K heads) over P positions with a pose of `pose_dim`.
    pub fn head_flops(&self, positions: usize, pose_dim: usize) -> f64 {
        let (p, h, k) = (positions, positions / 2, self.heads);
        let c = self.backbone.channels();
        2.0 * (k * ((p + pose_dim) * h + h * p + p * c)) as f64
    }

    /// The architecture as it is trained: without the options that only say
    /// how trained weights are used ([`Self::mirror`], [`Self::ground_crop`],
    /// [`Self::turn_blend`], [`Self::ground_gamma`]). Training, mining and
    /// validation see this model; the file it is saved to says the rest
    /// ([`Self::used_as`]).
    pub fn as_trained(&self) -> Self {
        Self {
            mirror: false,
            ground_crop: 0.0,
            turn_blend: false,
            ground_gamma: 0.0,
            ..self.clone()
        }
    }

    /// This architecture, used as `usage` says: its mirror, central crop,
    /// turn blending and tone curve.
    pub fn used_as(&self, usage: &Self) -> Self {
        Self {
            mirror: usage.mirror,
            ground_crop: usage.ground_crop,
            turn_blend: usage.turn_blend,
            ground_gamma: usage.ground_gamma,
            ..self.clone()
        }
    }

    /// What the ground head is told of a view's FOV (degrees) when it
    /// takes one ([`Self::fov_input`]): (FOV − 90°) / 30°, so 0 at the
    /// paper's 90° and −1 at 60°.
    pub fn fov_code(&self, fov_deg: f64) -> Option<f32> {
        self.fov_input.then(|| ((fov_deg - 90.0) / 30.0) as f32)
    }

    /// How many inputs the ground head's attention takes between the
    /// channel maximum and the pose: 1 when told the FOV, else 0.
    pub fn frame_inputs(&self) -> usize {
        usize::from(self.fov_input)
    }

    /// Descriptor length: K·C, twice that when mirrored ([`Self::mirror`]).
    pub fn descriptor_dim(&self) -> usize {
        self.head_dim() * if self.mirror { 2 } else { 1 }
    }

    /// What one SAFA head pass gives: K·C (the descriptor a network is
    /// trained on).
    pub fn head_dim(&self) -> usize {
        self.heads * self.backbone.channels()
    }

    /// The sign each pose component takes when the view and the tile are
    /// mirrored left to right: the heading's sine and the offset along the
    /// tile's columns change sign. The columns point east in a north-up
    /// tile and along the turned tile's right with heading bins, as
    /// [`Self::tile_pose`] gives it.
    pub fn mirror_signs(&self) -> [f32; 4] {
        self.pose.mirror_signs()
    }

    /// u of the mirrored pose: u signed by [`Self::mirror_signs`].
    pub fn mirror_pose(&self, u: [f32; 4]) -> [f32; 4] {
        let s = self.mirror_signs();
        std::array::from_fn(|i| u[i] * s[i])
    }

    /// Learnable parameters of both branches: convolutions and SAFA heads
    /// (`crate::safa`), as an f64 so that a nonsense config cannot overflow.
    pub fn parameters(&self) -> f64 {
        let mut conv = 0.0;
        let mut cin = 3.0;
        for l in self.backbone.layers() {
            match l {
                Layer::Conv(c) => {
                    let c = c as f64;
                    conv += cin * c * 9.0 + c;
                    cin = c;
                }
                Layer::Norm => conv += 2.0 * cin,
                Layer::Pool => {}
            }
        }
        let r = self.backbone.reduction() as f64;
        let head = |size: [usize; 2], pose: f64| {
            let p = (size[0] as f64 / r).floor() * (size[1] as f64 / r).floor();
            let h = (p / 2.0).floor();
            self.heads as f64 * ((p + pose) * h + h + h * p + p)
        };
        let ground_inputs = 4.0 + self.frame_inputs() as f64;
        2.0 * conv + head(self.sat_size, 0.0) + head(self.ground_size, ground_inputs)
    }

    /// The most parameters a model may have: 1 GiB of f32, 2.7 times the
    /// VGG-16 model at 512 × 512 tiles. A file whose config asks for more
    /// is refused before anything is allocated.
    pub const MAX_PARAMETERS: f64 = 268_435_456.0;

    /// Checks the sizes fit together and stay within what a model file can
    /// sensibly describe (a damaged or hostile config must not allocate
    /// without bound).
    pub fn validate(&self) -> Result<(), String> {
        let layers = self.backbone.layers();
        let pools = layers.iter().filter(|l| **l == Layer::Pool).count();
        if layers.len() > 64 || pools > 12 {
            return Err(format!(
                "{} layers with {pools} pools: at most 64 layers and 12 pools",
                layers.len()
            ));
        }
        if let Some(c) = layers.iter().find_map(|l| match l {
            Layer::Conv(c) if *c == 0 || *c > 4096 => Some(*c),
            _ => None,
        }) {
            return Err(format!("a convolution of {c} channels: 1 to 4,096"));
        }
        for (i, l) in layers.iter().enumerate() {
            let before = i.checked_sub(1).map(|j| layers[j]);
            let after = layers.get(i + 1).copied();
            let conv_before = layers[..i].iter().any(|l| matches!(l, Layer::Conv(_)));
            if *l == Layer::Norm
                && !(conv_before && matches!(before, Some(Layer::Conv(_) | Layer::Pool)))
            {
                return Err(format!(
                    "layer {i} is a norm after {before:?}: a norm follows a convolution or its pool"
                ));
            }
            if *l == Layer::Norm && after == Some(Layer::Pool) {
                return Err(format!(
                    "layer {i} is a norm before a pool: the pool runs with the convolution, \
                     so the norm must follow it (conv, pool, norm)"
                ));
            }
        }
        if self.heading_bins > 360 {
            return Err(format!(
                "{} heading bins: at most 360 (0 for north-up tiles)",
                self.heading_bins
            ));
        }
        let a = self.tile_sector_deg;
        if !(a.is_finite() && (0.0..=180.0).contains(&a)) {
            return Err(format!(
                "tile_sector_deg {a}: 0 (the whole tile) or a half-angle in (0, 180]"
            ));
        }
        if a > 0.0 && self.heading_bins == 0 {
            return Err(format!(
                "tile_sector_deg {a} needs heading bins: the sector lies in front of the heading that faces up"
            ));
        }
        let c = self.ground_canvas_deg;
        if !(c.is_finite() && (0.0..180.0).contains(&c)) {
            return Err(format!(
                "ground_canvas_deg {c}: 0 (views stretched to ground_size) or a FOV in (0, 180)"
            ));
        }
        let r = self.ground_crop;
        if !(r.is_finite() && (0.0..1.0).contains(&r)) {
            return Err(format!(
                "ground_crop {r}: 0 (off) or the central part's side, a fraction in (0, 1)"
            ));
        }
        if r > 0.0 && c > 0.0 {
            return Err(format!(
                "ground_crop {r} with ground_canvas_deg {c}: a canvas's centre is not a narrower view"
            ));
        }
        let g = self.ground_gamma;
        if !(g.is_finite() && (0.0..=4.0).contains(&g)) {
            return Err(format!(
                "ground_gamma {g}: 0 (off) or the tone curve's exponent, in (0, 4]"
            ));
        }
        if self.turn_blend && self.heading_bins < 2 {
            return Err(format!(
                "turn_blend with {} heading bins: it blends two turns of a tile, so it needs at least 2",
                self.heading_bins
            ));
        }
        if self.heads > 256 {
            return Err(format!("{} heads: at most 256", self.heads));
        }
        for (what, s) in [
            ("sat_size", self.sat_size),
            ("ground_size", self.ground_size),
        ] {
            if s.iter().any(|&v| v > 8192) {
                return Err(format!("{what} {s:?}: at most 8,192 pixels a side"));
            }
        }
        let n = self.parameters();
        if n > Self::MAX_PARAMETERS {
            return Err(format!(
                "{n:.3e} parameters: at most {:.3e}",
                Self::MAX_PARAMETERS
            ));
        }
        let r = self.backbone.reduction();
        for (what, s) in [
            ("sat_size", self.sat_size),
            ("ground_size", self.ground_size),
        ] {
            if s[0] % r != 0 || s[1] % r != 0 || s[0] < r || s[1] < r {
                return Err(format!(
                    "{what} {s:?} must be a positive multiple of the backbone's reduction {r}"
                ));
            }
        }
        let (ps, pg) = self.positions();
        if ps < 2 || pg < 2 {
            return Err("feature maps need at least 2 positions".into());
        }
        if self.heads == 0 {
            return Err("heads must be at least 1".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
