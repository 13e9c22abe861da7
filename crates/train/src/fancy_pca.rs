//! Fancy PCA colour augmentation (Krizhevsky et al., 2012), as ReWAG*
//! trains with it (`DESIGN.md` §5).
//!
//! Per image: the principal components (λ_j, p_j) of its RGB pixels (in
//! [0, 1]); every pixel gets the same shift Σ_j α_j λ_j p_j with
//! α_j ~ N(0, σ). The paper's "α = 1000" is stated in a convention it does
//! not give; here σ is the exposed strength in the units above.

// 3×3 linear algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

use image::RgbImage;

/// Mean, eigenvalues (descending) and unit eigenvectors of the RGB pixels'
/// covariance.
pub fn principal_components(img: &RgbImage) -> ([f64; 3], [f64; 3], [[f64; 3]; 3]) {
    let n = f64::from(img.width() * img.height()).max(1.0);
    let mut mean = [0.0; 3];
    for p in img.pixels() {
        for c in 0..3 {
            mean[c] += f64::from(p.0[c]) / 255.0 / n;
        }
    }
    let mut cov = [[0.0; 3]; 3];
    for p in img.pixels() {
        let d: [f64; 3] = std::array::from_fn(|c| f64::from(p.0[c]) / 255.0 - mean[c]);
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j] / n;
            }
        }
    }
    let (vals, vecs) = symmetric_eigen(cov);
    (mean, vals, vecs)
}

/// Eigen-decomposition of a symmetric 3×3 matrix by Jacobi rotations;
/// eigenvalues descending, eigenvectors as rows, each with a non-negative
/// largest component (so the result is unique).
pub fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-15 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-18 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
            // a ← Jᵀ a J, v ← v J (columns of v are eigenvectors).
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in &mut v {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let vals = order.map(|i| a[i][i]);
    let vecs = order.map(|i| {
        let e = [v[0][i], v[1][i], v[2][i]];
        let big = e
            .iter()
            .copied()
            .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
        if big < 0.0 {
            e.map(|x| -x)
        } else {
            e
        }
    });
    (vals, vecs)
}

/// The colour shift Σ α_j λ_j p_j for given α.
pub fn shift(vals: [f64; 3], vecs: [[f64; 3]; 3], alpha: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|c| (0..3).map(|j| alpha[j] * vals[j] * vecs[j][c]).sum())
}

/// Applies the shift for α (in [0, 1] pixel units), clamping to the range.
pub fn apply(img: &RgbImage, alpha: [f64; 3]) -> RgbImage {
    let (_, vals, vecs) = principal_components(img);
    let d = shift(vals, vecs, alpha);
    let mut out = img.clone();
    for p in out.pixels_mut() {
        for c in 0..3 {
            p.0[c] = ((f64::from(p.0[c]) / 255.0 + d[c]).clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
    out
}

/// Augments with α_j ~ N(0, σ).
pub fn augment(img: &RgbImage, sigma: f64, rng: &mut impl rand::Rng) -> RgbImage {
    use rand_distr::{Distribution, Normal};
    let n = Normal::new(0.0, sigma.max(0.0)).expect("finite sigma");
    apply(img, [n.sample(rng), n.sample(rng), n.sample(rng)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_example() {
        // Two pixels, (0, 0, 0) and (1, 1, 0) in [0, 1] units. Mean (½, ½, 0); the
        // covariance is ¼·[[1, 1, 0], [1, 1, 0], [0, 0, 0]]: eigenvalues
        // ½, 0, 0 with the first eigenvector (1, 1, 0)/√2.
        let mut img = RgbImage::new(2, 1);
        img.put_pixel(0, 0, image::Rgb([0, 0, 0]));
        img.put_pixel(1, 0, image::Rgb([255, 255, 0]));
        let (mean, vals, vecs) = principal_components(&img);
        assert!((mean[0] - 0.5).abs() < 1e-12 && (mean[1] - 0.5).abs() < 1e-12 && mean[2] == 0.0);
        assert!(
            (vals[0] - 0.5).abs() < 1e-12 && vals[1].abs() < 1e-12 && vals[2].abs() < 1e-12,
            "{vals:?}"
        );
        let r = std::f64::consts::FRAC_1_SQRT_2;
        assert!(
            (vecs[0][0] - r).abs() < 1e-12
                && (vecs[0][1] - r).abs() < 1e-12
                && vecs[0][2].abs() < 1e-12
        );
        // α = (0.4, ·, ·): shift = 0.4 · ½ · (1, 1, 0)/√2 ≈ 0.1414 on red and green.
        let d = shift(vals, vecs, [0.4, 3.0, -2.0]);
        assert!(
            (d[0] - 0.2 * r).abs() < 1e-12 && (d[1] - 0.2 * r).abs() < 1e-12 && d[2].abs() < 1e-12
        );
        let out = apply(&img, [0.4, 0.0, 0.0]);
        assert_eq!(out.get_pixel(0, 0).0, [36, 36, 0]); // round(0.14142·255) = 36
        assert_eq!(out.get_pixel(1, 0).0, [255, 255, 0]); // clamped
    }

    #[test]
    fn jacobi_diagonalizes() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 1.0]];
        let (vals, vecs) = symmetric_eigen(a);
        for k in 0..3 {
            let av: Vec<f64> = (0..3)
                .map(|i| (0..3).map(|j| a[i][j] * vecs[k][j]).sum())
                .collect();
            for i in 0..3 {
                assert!((av[i] - vals[k] * vecs[k][i]).abs() < 1e-10);
            }
        }
        assert!(vals[0] >= vals[1] && vals[1] >= vals[2]);
        assert!(((vals.iter().sum::<f64>()) - 8.0).abs() < 1e-10);
    }
}
