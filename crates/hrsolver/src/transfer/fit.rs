//! The least-squares fits a transfer keeps of its receiver samples: one
//! irradiance vector for the light on their faces ([`NormalFit`]) and the
//! gradient of a value across a planar receiver ([`GradientFit`]).

use glam::DVec3;

/// Least-squares fit of one irradiance vector to per-sample irradiances,
/// accumulated sample by sample: for receiver samples with unit face
/// normals `n_k` and irradiances on their faces `h_k`, the `m` minimising
/// `Σ (n_k · m − h_k)²` (ridge-regularised by 1e-3 of the normals' moment,
/// so that planar receivers, whose normals all agree, get their normal times
/// the mean), then scaled so that the mean of `(n_k · m)⁺` is the mean of
/// `h_k`: the power the receiver takes is what its samples take. Several
/// right-hand sides (`C`: channels, or visible and unoccluded) share the
/// normals.
#[derive(Clone)]
pub struct NormalFit<const C: usize> {
    moment: glam::DMat3,
    normal_sum: DVec3,
    g: [DVec3; C],
    h: [f64; C],
    hh: [f64; C],
    count: usize,
    /// The normals, for the rescale (on the stack for up to 64 samples).
    first: [DVec3; 64],
    more: Vec<DVec3>,
}

impl<const C: usize> Default for NormalFit<C> {
    fn default() -> Self {
        NormalFit {
            moment: glam::DMat3::ZERO,
            normal_sum: DVec3::ZERO,
            g: [DVec3::ZERO; C],
            h: [0.0; C],
            hh: [0.0; C],
            count: 0,
            first: [DVec3::ZERO; 64],
            more: Vec::new(),
        }
    }
}

impl<const C: usize> NormalFit<C> {
    /// A sample with unit face normal `n` and irradiances `h` on its face.
    pub fn push(&mut self, n: DVec3, h: [f64; C]) {
        self.moment += glam::DMat3::from_cols(n * n.x, n * n.y, n * n.z);
        self.normal_sum += n;
        for ((g, sum), &hc) in self.g.iter_mut().zip(self.h.iter_mut()).zip(&h) {
            *g += n * hc;
            *sum += hc;
        }
        for (q, &hc) in self.hh.iter_mut().zip(&h) {
            *q += hc * hc;
        }
        if self.count < self.first.len() {
            self.first[self.count] = n;
        } else {
            self.more.push(n);
        }
        self.count += 1;
    }

    /// Samples pushed.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Mean irradiance per right-hand side.
    pub fn mean(&self) -> [f64; C] {
        let n = self.count.max(1) as f64;
        self.h.map(|h| h / n)
    }

    /// The fitted vectors.
    pub fn fit(&self) -> [DVec3; C] {
        self.fit_with_misfit().0
    }

    /// [`NormalFit::fit`] and, per right-hand side, how far the one vector
    /// is from the samples: the RMS of `n_k · m − h_k` (before the
    /// rescale) over the mean of `h_k` (0 where that mean is 0).
    pub fn fit_with_misfit(&self) -> ([DVec3; C], [f64; C]) {
        let mut misfit = [0.0; C];
        if self.count == 0 {
            return ([DVec3::ZERO; C], misfit);
        }
        let n = self.count as f64;
        let moment = self.moment * (1.0 / n);
        let ridge = 1e-3 * (moment.x_axis.x + moment.y_axis.y + moment.z_axis.z).max(f64::MIN_POSITIVE);
        let inverse = (moment + glam::DMat3::from_diagonal(DVec3::splat(ridge))).inverse();
        let normals = self.first[..self.count.min(self.first.len())].iter().chain(&self.more);
        let mut out = [DVec3::ZERO; C];
        for (c, ((o, g), h)) in out.iter_mut().zip(&self.g).zip(&self.h).enumerate() {
            let want = h / n;
            if !(want > 0.0) {
                continue;
            }
            let m = inverse * (*g / n);
            let res = self.hh[c] - 2.0 * m.dot(*g) + m.dot(self.moment * m);
            misfit[c] = (res.max(0.0) / n).sqrt() / want;
            let got = normals.clone().map(|v| v.dot(m).max(0.0)).sum::<f64>() / n;
            *o = if got > 0.0 && m.is_finite() {
                m * (want / got)
            } else {
                // Nothing fits (the samples' faces cancel): the mean normal.
                self.normal_sum.normalize_or_zero() * want
            };
        }
        (out, misfit)
    }
}

/// The least-squares gradient of values sampled at points of a (nearly)
/// planar receiver: `f(y) ≈ mean + g · (y − ȳ)`, with g in the plane of the
/// samples' mean normal.
#[derive(Clone, Copy, Debug, Default)]
pub struct GradientFit {
    /// Moments: count, Σ y, Σ f, Σ y yᵀ, Σ f y, Σ n.
    k: usize,
    sy: DVec3,
    sf: f64,
    syy: glam::DMat3,
    syf: DVec3,
    sn: DVec3,
}

impl GradientFit {
    /// A value `f` at `y`, on a face with normal `n`.
    pub fn push(&mut self, y: DVec3, n: DVec3, f: f64) {
        self.k += 1;
        self.sy += y;
        self.sf += f;
        self.syy += glam::DMat3::from_cols(y * y.x, y * y.y, y * y.z);
        self.syf += y * f;
        self.sn += n;
    }

    /// The mean of the values (0 without any).
    pub fn mean(&self) -> f64 {
        self.sf / self.k.max(1) as f64
    }

    /// The gradient, zero for fewer than six samples or where the points
    /// do not span the plane.
    pub fn gradient(&self) -> DVec3 {
        let k = self.k;
        if k < 6 {
            return DVec3::ZERO;
        }
        let kf = k as f64;
        let (my, mf) = (self.sy / kf, self.sf / kf);
        let cov = self.syy * (1.0 / kf) - glam::DMat3::from_cols(my * my.x, my * my.y, my * my.z);
        let b = self.syf / kf - my * mf;
        let n = self.sn.normalize_or_zero();
        // The samples lie in (about) a plane: the normal direction is made
        // stiff so the fit stays within it.
        let tr = cov.x_axis.x + cov.y_axis.y + cov.z_axis.z;
        if !(tr > 0.0) {
            return DVec3::ZERO;
        }
        let stiff = cov + glam::DMat3::from_cols(n * n.x, n * n.y, n * n.z) * tr;
        if stiff.determinant().abs() < 1e-12 * tr * tr * tr {
            return DVec3::ZERO;
        }
        let g = stiff.inverse() * b;
        let g = g - n * n.dot(g);
        if g.is_finite() {
            g
        } else {
            DVec3::ZERO
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The misfit is what one vector cannot fit: none where the light on
    /// every face is `n · m` for one `m` (a fold lit from one side), the
    /// samples' spread over their mean where all faces face one way (a
    /// planar receiver half in shade), and the same after the rescale.
    #[test]
    fn the_misfit_is_what_one_vector_cannot_fit() {
        let m = DVec3::new(0.3, 0.2, 1.0);
        let mut fit = NormalFit::<1>::default();
        for k in 0..16 {
            let a = k as f64 * 0.4;
            let n = DVec3::new(0.6 * a.cos(), 0.6 * a.sin(), 0.8);
            fit.push(n, [n.dot(m)]);
        }
        let (v, [misfit]) = fit.fit_with_misfit();
        assert!(misfit < 2e-3, "{misfit}");
        assert!((v[0] - m).length() < 1e-2 * m.length(), "{:?}", v[0]);
        // Half the samples of a planar receiver in shade: h ∈ {0, 2}.
        let mut fit = NormalFit::<1>::default();
        for k in 0..16 {
            fit.push(DVec3::Z, [if k % 2 == 0 { 2.0 } else { 0.0 }]);
        }
        let (v, [misfit]) = fit.fit_with_misfit();
        assert!((misfit - 1.0).abs() < 1e-2, "{misfit}");
        assert!((v[0] - DVec3::Z).length() < 1e-9, "{:?}", v[0]);
        // Uniform light on one plane: none but the ridge's shrink.
        let mut fit = NormalFit::<1>::default();
        for _ in 0..16 {
            fit.push(DVec3::Z, [0.7]);
        }
        let misfit = fit.fit_with_misfit().1[0];
        assert!(misfit < 2e-3, "{misfit} (the ridge alone leaves 1e-3)");
        // No light: none, not a division by zero.
        let mut fit = NormalFit::<1>::default();
        fit.push(DVec3::Z, [0.0]);
        assert_eq!(fit.fit_with_misfit().1, [0.0]);
    }
}
