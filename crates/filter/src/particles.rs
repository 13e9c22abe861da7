use rewag_geo::Enu;

/// The particle cloud, stored as a structure of arrays so that each pass
/// (motion, likelihood, weights) streams through memory once.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    /// East, metres (ENU).
    pub x: Vec<f64>,
    /// North, metres (ENU).
    pub y: Vec<f64>,
    /// Per-particle camera heading in radians (azimuth), when the filter
    /// tracks heading; `None` when every particle shares the compass heading.
    pub heading: Option<Vec<f64>>,
    /// Log weights, normalized so that Σ exp = 1 after every update.
    pub log_weight: Vec<f64>,
}

impl Particles {
    /// Particles at the given positions with equal weights.
    pub fn from_positions(positions: &[Enu], heading: Option<Vec<f64>>) -> Self {
        let n = positions.len();
        let lw = if n == 0 { 0.0 } else { -(n as f64).ln() };
        Self {
            x: positions.iter().map(|p| p.x).collect(),
            y: positions.iter().map(|p| p.y).collect(),
            heading,
            log_weight: vec![lw; n],
        }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn position(&self, i: usize) -> Enu {
        Enu::new(self.x[i], self.y[i])
    }

    /// Normalized weights (not logs), written into `out`.
    pub fn weights_into(&self, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.log_weight.iter().map(|lw| lw.exp()));
    }

    /// Sets every weight to 1/N.
    pub fn equalize(&mut self) {
        let lw = -(self.len().max(1) as f64).ln();
        self.log_weight.iter_mut().for_each(|w| *w = lw);
    }
}
