use crate::backbone::ConvStack;
use crate::config::{ConvInit, NetConfig};
use crate::safa::Safa;
use crate::shortcut::{FrameScorer, PoseBasis, MAX_MEMBERS};
use crate::weights::WeightError;
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use rewag_geo::Tiling;

mod file;
use file::{CONFIG_KEY, MEMBERS_KEY, SIGMA_KEY, TILE_SIDE_KEY, TILE_STRIDE_KEY};

/// The two branches (weights not shared, as in VIGOR/SAFA).
#[derive(Module, Debug)]
pub struct Siamese {
    pub sat_backbone: ConvStack,
    pub ground_backbone: ConvStack,
    pub sat_head: Safa,
    pub ground_head: Safa,
}

/// A model: its architecture, its weights and their content hash.
#[derive(Debug, Clone)]
pub struct Model {
    pub config: NetConfig,
    pub net: Siamese,
    pub device: Device,
    /// The σ of the filter's similarity likelihood that this model's scores
    /// call for, once measured (`rewag calibrate`): how to use the weights,
    /// not part of them, so outside the content hash — calibrating a model
    /// leaves its databases valid.
    pub similarity_sigma: Option<f64>,
    /// The tiles it was trained on: their side (the ground each image
    /// shows) and the grid of centres its positives were drawn for. A
    /// database must be built on the same side, or its pixels mean
    /// another scale. Absent in files written before it was recorded
    /// (they were all trained on [`Tiling::PAPER`]). Outside the content
    /// hash, as σ is.
    pub tiling: Option<Tiling>,
    /// An ensemble's further members: networks of the same architecture
    /// scored beside `net`, the model's score their mean
    /// ([`FrameScorer::ensemble`]); empty for one network. Training trains
    /// `net` alone; the per-network methods ([`Self::satellite`],
    /// [`Self::view_frame`], [`Self::pose_basis`], …) are `net`'s, and
    /// [`Self::tile_descriptors`] and [`Self::frame_scorer`] the whole
    /// model's.
    pub ensemble: Vec<Siamese>,
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("invalid architecture: {0}")]
    Config(String),
    #[error(transparent)]
    Weights(#[from] WeightError),
    #[error("{path}: not a rewag model file (no `{CONFIG_KEY}` in its metadata)")]
    NotAModel { path: String },
    #[error("{path}: `{CONFIG_KEY}` does not parse: {why}")]
    BadConfig { path: String, why: String },
    #[error("{path}: the file's architecture differs from the one asked for:\n  file:  {file}\n  asked: {asked}")]
    Mismatch {
        path: String,
        file: String,
        asked: String,
    },
    #[error("{path}: `{SIGMA_KEY}` is {value:?}, not a positive number")]
    BadSigma { path: String, value: String },
    #[error("{path}: `{TILE_SIDE_KEY}` / `{TILE_STRIDE_KEY}` are {side:?} / {stride:?}: {why}")]
    BadTiling {
        path: String,
        side: Option<String>,
        stride: Option<String>,
        why: String,
    },
    #[error("{path}: `{MEMBERS_KEY}` is {value:?}, not a count of 1 to {MAX_MEMBERS} networks")]
    BadMembers { path: String, value: String },
    #[error("ensemble members differ: {why}")]
    Ensemble { why: String },
    #[error(
        "{path}: content hash {found} differs from the recorded {recorded}: the file is damaged"
    )]
    Hash {
        path: String,
        recorded: String,
        found: String,
    },
}

/// One frame's backbone output through one network, computed once and
/// shared by all particles.
#[derive(Debug, Clone)]
pub struct GroundFrame {
    /// F as [C, P] of each image of the view: the view, then its central
    /// crop when the model crops ([`NetConfig::ground_crop`]). Their
    /// descriptors are summed.
    pub features: Vec<Tensor<2>>,
    /// The mirror images' F, in the same order, when the model is mirrored
    /// (else empty).
    pub mirrored: Vec<Tensor<2>>,
    /// Each image's FOV code ([`NetConfig::fov_code`]), its mirror
    /// image's too: `None` for a model not told the FOV.
    pub fov_codes: Vec<Option<f32>>,
}

fn flat<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .as_slice::<f32>()
        .expect("f32")
        .to_vec()
}

impl Model {
    /// A freshly initialized model (seeded), PyTorch's default draws.
    pub fn new(config: NetConfig, device: &Device, seed: u64) -> Result<Self, ModelError> {
        Self::initialized(config, ConvInit::Torch, device, seed)
    }

    /// A freshly initialized model (seeded), its convolutions drawn as
    /// `conv_init` says.
    pub fn initialized(
        config: NetConfig,
        conv_init: ConvInit,
        device: &Device,
        seed: u64,
    ) -> Result<Self, ModelError> {
        config.validate().map_err(ModelError::Config)?;
        let mut rng = <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(seed);
        let (ps, pg) = config.positions();
        let layers = config.backbone.layers();
        let net = Siamese {
            sat_backbone: ConvStack::new(&layers, conv_init, device, &mut rng),
            ground_backbone: ConvStack::new(&layers, conv_init, device, &mut rng),
            sat_head: Safa::new(config.heads, ps, 0, 0, device, &mut rng),
            ground_head: Safa::new(
                config.heads,
                pg,
                config.frame_inputs(),
                config.pose.dim(),
                device,
                &mut rng,
            ),
        };
        Ok(Self {
            config,
            net,
            device: device.clone(),
            similarity_sigma: None,
            tiling: None,
            ensemble: Vec::new(),
        })
    }

    /// Unit descriptors [B, K·C] of satellite images [B, 3, H, W].
    pub fn satellite(&self, images: Tensor<4>) -> Tensor<2> {
        satellite(&self.net, images)
    }

    /// The networks it scores with: `net`, then the ensemble's others.
    pub fn members(&self) -> impl Iterator<Item = &Siamese> {
        std::iter::once(&self.net).chain(&self.ensemble)
    }

    /// How many networks score a frame: 1, or an ensemble's members.
    pub fn member_count(&self) -> usize {
        1 + self.ensemble.len()
    }

    /// The length of its tile descriptors: a network's
    /// [`NetConfig::descriptor_dim`], times the members of an ensemble.
    pub fn descriptor_len(&self) -> usize {
        self.config.descriptor_dim() * self.member_count()
    }

    /// Unit descriptors of satellite tiles of any size (resized to the
    /// model's input), row-major [tiles × D]: what a database stores.
    /// Mirrored ([`NetConfig::mirror`]): each network's part is the tile's
    /// and its mirror image's, each over √2. An ensemble of M: each row is
    /// its members' descriptors end to end, each over √M.
    pub fn tile_descriptors(&self, tiles: &[&image::RgbImage]) -> Vec<f32> {
        let c = &self.config;
        let images = crate::preprocess::tiles(tiles, c, &self.device);
        let flipped = c.mirror.then(|| {
            let flipped: Vec<image::RgbImage> = tiles
                .iter()
                .map(|t| image::imageops::flip_horizontal(*t))
                .collect();
            let refs: Vec<&image::RgbImage> = flipped.iter().collect();
            crate::preprocess::tiles(&refs, c, &self.device)
        });
        // Each member's rows, and each part's scale (its share of a unit row).
        let half = c.head_dim();
        let members = self.member_count();
        let parts = members * if c.mirror { 2 } else { 1 };
        let scale = 1.0 / (parts as f32).sqrt();
        let described: Vec<Vec<f32>> = self
            .members()
            .flat_map(|net| {
                let plain = flat(satellite(net, images.clone()));
                let mirrored = flipped.clone().map(|f| flat(satellite(net, f)));
                std::iter::once(plain).chain(mirrored)
            })
            .collect();
        if parts == 1 {
            return described.into_iter().next().expect("one part");
        }
        let mut rows = Vec::with_capacity(tiles.len() * parts * half);
        for t in 0..tiles.len() {
            for part in &described {
                rows.extend(part[t * half..(t + 1) * half].iter().map(|v| v * scale));
            }
        }
        rows
    }

    /// Unit descriptors [B, K·C] of ground images [B, 3, H, W] of FOVs
    /// `fovs_deg` (ignored by a model not told them) at poses [B, d]
    /// (ignored by a model without pose input).
    pub fn ground(
        &self,
        images: Tensor<4>,
        fovs_deg: &[f64],
        poses: Option<Tensor<2>>,
    ) -> Tensor<2> {
        let f = self.net.ground_backbone.forward(images);
        let [b, c, h, w] = f.dims();
        let fov = self.fov_tensor(fovs_deg);
        self.net
            .ground_head
            .forward(f.reshape([b, c, h * w]), fov, poses)
    }

    /// The FOV codes [B, 1] of views of FOVs `fovs_deg`, for a ground head
    /// told them; `None` for one that is not.
    pub fn fov_tensor(&self, fovs_deg: &[f64]) -> Option<Tensor<2>> {
        self.config.fov_input.then(|| {
            let codes = fovs_deg.iter().filter_map(|&f| self.config.fov_code(f));
            let data = TensorData::new(codes.collect::<Vec<f32>>(), [fovs_deg.len(), 1]);
            Tensor::from_data(data, &self.device)
        })
    }

    /// The backbone pass of a view's images [B, 3, H, W] of FOVs `fovs_deg`
    /// (the view, and its central crop when the model crops:
    /// [`Self::view_frame`] makes them), and of their mirror images in the
    /// same batch when the model is mirrored.
    pub fn ground_frame(&self, images: Tensor<4>, fovs_deg: &[f64]) -> GroundFrame {
        self.ground_frame_of(&self.net, images, fovs_deg)
    }

    /// [`Self::ground_frame`] through one of its networks.
    fn ground_frame_of(&self, net: &Siamese, images: Tensor<4>, fovs_deg: &[f64]) -> GroundFrame {
        let n = images.dims()[0];
        assert_eq!(fovs_deg.len(), n, "one FOV per image");
        let fov_codes = fovs_deg.iter().map(|&f| self.config.fov_code(f)).collect();
        let images = if self.config.mirror {
            Tensor::cat(vec![images.clone(), images.flip([3])], 0)
        } else {
            images
        };
        let f = net.ground_backbone.forward(images);
        let [b, c, h, w] = f.dims();
        let mut features: Vec<Tensor<2>> = f
            .reshape([b, c, h * w])
            .chunk(b, 0)
            .into_iter()
            .map(|t| t.reshape([c, h * w]))
            .collect();
        let mirrored = features.split_off(n);
        GroundFrame {
            features,
            mirrored,
            fov_codes,
        }
    }

    /// The backbone pass of one view of any size and of horizontal FOV
    /// `fov_deg`: through the model's tone curve when it has one, resized
    /// to the ground input, with its central crop when the model crops
    /// (cut from the view as given, so a large camera frame keeps its
    /// detail; its FOV the narrower one of its width).
    pub fn view_frame(&self, view: &image::RgbImage, fov_deg: f64) -> GroundFrame {
        let (images, fovs) = self.view_images(view, fov_deg);
        self.ground_frame(images, &fovs)
    }

    /// The frame's scorer ([`FrameScorer`]): [`Self::view_frame`] and
    /// [`Self::pose_basis`] through each of the model's networks, the view
    /// prepared once.
    pub fn frame_scorer(&self, view: &image::RgbImage, fov_deg: f64) -> FrameScorer {
        let (images, fovs) = self.view_images(view, fov_deg);
        let bases: Vec<PoseBasis> = self
            .members()
            .map(|net| self.pose_basis_of(net, &self.ground_frame_of(net, images.clone(), &fovs)))
            .collect();
        FrameScorer::ensemble(&bases)
    }

    /// A view's images as the ground branch takes them, and their FOVs
    /// ([`Self::view_frame`]).
    fn view_images(&self, view: &image::RgbImage, fov_deg: f64) -> (Tensor<4>, Vec<f64>) {
        let c = &self.config;
        let toned = (c.ground_gamma > 0.0).then(|| crate::preprocess::tone(view, c.ground_gamma));
        let view = toned.as_ref().unwrap_or(view);
        let crop =
            (c.ground_crop > 0.0).then(|| crate::preprocess::central_crop(view, c.ground_crop));
        let mut views = vec![view];
        let mut fovs = vec![fov_deg];
        if let Some(crop) = &crop {
            views.push(crop);
            let half = (fov_deg.to_radians() / 2.0).tan() * c.ground_crop;
            fovs.push(2.0 * half.atan().to_degrees());
        }
        let images = crate::preprocess::batch(&views, c.ground_size, c.normalization, &self.device);
        (images, fovs)
    }

    /// The direct evaluation: the full SAFA head once per pose [N, d], the
    /// descriptors of a view's images summed. Mirrored: the mirror images'
    /// at the mirrored poses end to end with the plain ones, normalized as
    /// one vector.
    pub fn ground_at_poses(&self, frame: &GroundFrame, poses: Tensor<2>) -> Tensor<2> {
        let head = &self.net.ground_head;
        let summed = |features: &[Tensor<2>], poses: &Tensor<2>| {
            features
                .iter()
                .zip(&frame.fov_codes)
                .map(|(f, &fov)| head.descriptors_shared(f.clone(), fov, poses.clone()))
                .reduce(|a, b| a + b)
                .expect("a frame has at least one image")
        };
        let plain = summed(&frame.features, &poses);
        if frame.mirrored.is_empty() {
            return crate::safa::l2_normalize(plain);
        }
        let d = poses.dims()[1];
        let signs = Tensor::<1>::from_data(
            TensorData::new(self.config.mirror_signs()[..d].to_vec(), [d]),
            &self.device,
        );
        let flipped = poses * signs.unsqueeze_dim::<2>(0);
        crate::safa::l2_normalize(Tensor::cat(
            vec![plain, summed(&frame.mirrored, &flipped)],
            1,
        ))
    }

    /// g0 and G of one frame (the shortcut's per-frame basis): the sum of
    /// its images' (sums of affine maps are affine). Mirrored: both halves'
    /// end to end, the mirror images' G with its columns signed by
    /// [`NetConfig::mirror_signs`], so that g(u) stays affine.
    pub fn pose_basis(&self, frame: &GroundFrame) -> PoseBasis {
        self.pose_basis_of(&self.net, frame)
    }

    /// [`Self::pose_basis`] through one of its networks, of that network's frame.
    fn pose_basis_of(&self, net: &Siamese, frame: &GroundFrame) -> PoseBasis {
        let summed = |features: &[Tensor<2>]| {
            features
                .iter()
                .zip(&frame.fov_codes)
                .map(|(f, &fov)| self.head_basis(net, f, fov))
                .reduce(|mut a, b| {
                    a.g0.iter_mut().zip(&b.g0).for_each(|(x, y)| *x += y);
                    a.g.iter_mut().zip(&b.g).for_each(|(x, y)| *x += y);
                    a
                })
                .expect("a frame has at least one image")
        };
        let plain = summed(&frame.features);
        if frame.mirrored.is_empty() {
            return plain;
        }
        let other = summed(&frame.mirrored);
        let d = self.config.pose.dim();
        let signs = self.config.mirror_signs();
        let mut g = plain.g;
        g.extend(
            other
                .g
                .chunks_exact(d.max(1))
                .flat_map(|row| row.iter().zip(signs).map(|(v, s)| v * s)),
        );
        let mut g0 = plain.g0;
        g0.extend(other.g0);
        PoseBasis {
            encoding: plain.encoding,
            g0,
            g,
        }
    }

    /// g0 and G of one backbone output F [C, P] through the ground head,
    /// with its FOV code when the head takes one.
    fn head_basis(&self, net: &Siamese, features: &Tensor<2>, fov: Option<f32>) -> PoseBasis {
        let head = &net.ground_head;
        let [c, p] = features.dims();
        let [k, zin, h] = head.w1.val().dims();
        let frame = head.frame_dim;
        let d = zin - p - frame;
        let f = flat(features.clone());
        // z's inputs that are the same at every pose: m, then φ.
        let mut m: Vec<f64> = (0..p)
            .map(|j| {
                (0..c)
                    .map(|ch| f64::from(f[ch * p + j]))
                    .fold(f64::MIN, f64::max)
            })
            .collect();
        let (w1, b1, w2, b2) = (
            flat(head.w1.val()),
            flat(head.b1.val()),
            flat(head.w2.val()),
            flat(head.b2.val()),
        );
        if frame > 0 {
            let phi = fov.expect("a head told the FOV is given the frame's");
            m.push(f64::from(phi));
        }
        let shared = p + frame;
        // Per head, the attention's constant part a0 (P) and its pose part A
        // (d × P); then g0 and G for all heads in one product F · [a0 | A]ᵀ.
        let cols = k * (1 + d);
        let mut basis = vec![0.0f32; p * cols];
        for kk in 0..k {
            let w1k = &w1[kk * zin * h..(kk + 1) * zin * h];
            let w2k = &w2[kk * h * p..(kk + 1) * h * p];
            let hidden0: Vec<f64> = (0..h)
                .map(|j| {
                    f64::from(b1[kk * h + j])
                        + (0..shared)
                            .map(|i| m[i] * f64::from(w1k[i * h + j]))
                            .sum::<f64>()
                })
                .collect();
            for q in 0..p {
                let a0 = f64::from(b2[kk * p + q])
                    + (0..h)
                        .map(|j| hidden0[j] * f64::from(w2k[j * p + q]))
                        .sum::<f64>();
                basis[q * cols + kk * (1 + d)] = a0 as f32;
                for r in 0..d {
                    let a = (0..h)
                        .map(|j| f64::from(w1k[(shared + r) * h + j]) * f64::from(w2k[j * p + q]))
                        .sum::<f64>();
                    basis[q * cols + kk * (1 + d) + 1 + r] = a as f32;
                }
            }
        }
        let basis = Tensor::<2>::from_data(TensorData::new(basis, [p, cols]), &self.device);
        let prod = flat(features.clone().matmul(basis)); // [C, K·(1+d)]
        let dim = k * c;
        let (mut g0, mut g) = (vec![0.0f32; dim], vec![0.0f32; dim * d]);
        for kk in 0..k {
            for ch in 0..c {
                let row = &prod[ch * cols + kk * (1 + d)..ch * cols + (kk + 1) * (1 + d)];
                let out = kk * c + ch;
                g0[out] = row[0];
                g[out * d..(out + 1) * d].copy_from_slice(&row[1..]);
            }
        }
        PoseBasis {
            encoding: self.config.pose,
            g0,
            g,
        }
    }

    /// Poses [N, d] as a tensor from encoded rows.
    pub fn pose_tensor(&self, poses: &[[f32; 4]]) -> Tensor<2> {
        let d = self.config.pose.dim().max(1);
        let flat: Vec<f32> = poses.iter().flat_map(|u| u[..d].iter().copied()).collect();
        Tensor::from_data(TensorData::new(flat, [poses.len(), d]), &self.device)
    }
}

/// Unit descriptors [B, K·C] of satellite images [B, 3, H, W] through one network.
fn satellite(net: &Siamese, images: Tensor<4>) -> Tensor<2> {
    let f = net.sat_backbone.forward(images);
    let [b, c, h, w] = f.dims();
    net.sat_head.forward(f.reshape([b, c, h * w]), None, None)
}
