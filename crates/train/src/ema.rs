//! An exponential moving average of the weights (Polyak averaging, as in
//! Sample4Geo's and most contrastive recipes' evaluation copies): the model
//! validated and saved is the average of the recent steps' weights, which
//! smooths the last steps' noise without changing what training does.
//!
//! The decay of update n (0-based) is `min(decay, (1 + n) / (10 + n))`, so
//! that the first updates do not hold the random initialization for
//! thousands of steps; it is a function of n alone, and the average is part
//! of the checkpoint, so a resumed run averages exactly as an unbroken one.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;
use rewag_net::Model;

/// The average, a plain (tape-free) copy of the model.
#[derive(Debug, Clone)]
pub struct Ema {
    pub model: Model,
    pub decay: f64,
}

/// Every float parameter, flattened, in visiting order.
struct Flatten(Vec<Tensor<1>>);
impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

/// `average ← d · average + (1 − d) · current`, parameter by parameter.
struct Blend {
    current: std::vec::IntoIter<Tensor<1>>,
    decay: f32,
}
impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let current = self
            .current
            .next()
            .expect("the average and the model are one architecture");
        let d = self.decay;
        param.map(|avg| {
            let cur = current.reshape(avg.shape());
            avg.mul_scalar(d).add(cur.mul_scalar(1.0 - d))
        })
    }
}

impl Ema {
    /// An average that starts at `model`'s weights.
    pub fn new(model: &Model, decay: f64) -> Self {
        Self {
            model: crate::trainer::inference_copy(model),
            decay,
        }
    }

    /// The decay of update `n` (0-based).
    pub fn decay_at(&self, n: usize) -> f64 {
        self.decay.min((1.0 + n as f64) / (10.0 + n as f64))
    }

    /// Folds `model`'s current weights into the average as update `n`.
    pub fn update(&mut self, model: &Model, n: usize) {
        let mut flat = Flatten(Vec::new());
        model.net.valid().visit(&mut flat);
        let mut blend = Blend {
            current: flat.0.into_iter(),
            decay: self.decay_at(n) as f32,
        };
        self.model.net = self.model.net.clone().map(&mut blend);
        assert!(
            blend.current.next().is_none(),
            "the average and the model are one architecture"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;
    use rewag_net::NetConfig;

    fn weights(model: &Model) -> Vec<f32> {
        let mut flat = Flatten(Vec::new());
        model.net.visit(&mut flat);
        flat.0
            .into_iter()
            .flat_map(|t| t.into_data().try_to_vec::<f32>().unwrap())
            .collect()
    }

    #[test]
    fn decay_warms_up_then_holds() {
        let model = Model::new(NetConfig::tiny(), &Device::flex(), 1).unwrap();
        let ema = Ema::new(&model, 0.999);
        assert_eq!(ema.decay_at(0), 0.1); // (1 + 0) / (10 + 0)
        assert!((ema.decay_at(90) - 0.91).abs() < 1e-12); // 91 / 100
        assert_eq!(ema.decay_at(1_000_000), 0.999);
    }

    #[test]
    fn an_update_blends_every_parameter_by_hand() {
        let a = Model::new(NetConfig::tiny(), &Device::flex(), 1).unwrap();
        let b = Model::new(NetConfig::tiny(), &Device::flex(), 2).unwrap();
        let mut ema = Ema::new(&a, 0.75);
        assert_eq!(weights(&ema.model), weights(&a));
        // Update 100: the decay is min(0.75, 101/110) = 0.75.
        ema.update(&b, 100);
        let (wa, wb, we) = (weights(&a), weights(&b), weights(&ema.model));
        assert_eq!(we.len(), wa.len());
        assert!(wa != wb, "two seeds must give two models");
        for ((x, y), e) in wa.iter().zip(&wb).zip(&we) {
            let want = 0.75 * x + 0.25 * y;
            assert!(
                (e - want).abs() <= 1e-6 * (1.0 + want.abs()),
                "{e} != {want}"
            );
        }
        // The model averaged from is left as it was.
        assert_eq!(weights(&b), wb);
    }
}
