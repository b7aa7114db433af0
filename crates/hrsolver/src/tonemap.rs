//! Tone mapping: Reinhard et al. 2002, global operator, then sRGB encoding.
//!
//! | parameter | default | meaning |
//! |---|---|---|
//! | `key` (a) | 0.18 | the scene's log-average luminance maps to this ("middle grey") |
//! | `white` (L_white) | the largest scaled luminance | scaled luminance that maps to 1; smaller values burn out highlights |
//!
//! With `L` the scaled luminance `a · Lw / L̄w` (L̄w the log-average of the
//! world luminance, `exp(mean(ln(δ + Lw)))` over the values above δ = 1e-3
//! of the largest luminance — relative, so that scaling the scene changes
//! nothing, and unlit surfaces do not set the exposure), the display luminance is `Ld = L (1 + L / L_white²) / (1 + L)`,
//! and each RGB channel is scaled by `Ld / Lw`. Luminance uses Rec. 709
//! weights.

use glam::DVec3;

/// Reinhard 2002 global tone mapping parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reinhard {
    /// Key value a.
    pub key: f64,
    /// White point in scaled luminance; `None` picks the largest.
    pub white: Option<f64>,
}

impl Default for Reinhard {
    fn default() -> Self {
        Self { key: 0.18, white: None }
    }
}

/// A Reinhard operator fitted to a scene: maps any linear colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fitted {
    /// `a / L̄w`: world luminance to scaled luminance.
    pub scale: f64,
    /// White point in scaled luminance.
    pub white: f64,
}

impl Fitted {
    /// Display-linear colour in [0, 1] of linear colour `c`.
    pub fn apply(&self, c: DVec3) -> DVec3 {
        let lw = luminance(c);
        if !(lw > 0.0) || !lw.is_finite() {
            return DVec3::ZERO;
        }
        let w2 = (self.white * self.white).max(f64::MIN_POSITIVE);
        let l = lw * self.scale;
        let ld = l * (1.0 + l / w2) / (1.0 + l);
        (c * (ld / lw)).clamp(DVec3::ZERO, DVec3::ONE)
    }
}

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: DVec3) -> f64 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The sRGB transfer function, encoding a linear value in [0, 1].
pub fn linear_to_srgb(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.0031308 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

impl Reinhard {
    /// The operator fitted to `colours` (weighted by `weights`): its scale
    /// `a / L̄w` and white point; `None` when nothing is lit.
    pub fn fit(&self, colours: &[DVec3], weights: Option<&[f64]>) -> Option<Fitted> {
        // δ keeps log(0) finite. It is relative to the brightest value, so
        // the result does not change when the whole scene is scaled (emission
        // in any unit gives the same picture).
        let brightest = colours
            .iter()
            .map(|c| luminance(*c))
            .filter(|l| l.is_finite())
            .fold(0.0, f64::max);
        let delta = (brightest * 1e-9).max(f64::MIN_POSITIVE);
        let mut wsum = 0.0;
        let mut lsum = 0.0;
        for (i, c) in colours.iter().enumerate() {
            let w = weights.map_or(1.0, |w| w[i]);
            let l = luminance(*c).max(0.0);
            if w > 0.0 && l.is_finite() {
                lsum += w * (delta + l).ln();
                wsum += w;
            }
        }
        if wsum == 0.0 {
            return None;
        }
        let log_avg = (lsum / wsum).exp();
        let scale = self.key / log_avg;
        let white = self.white.unwrap_or_else(|| {
            colours
                .iter()
                .map(|c| luminance(*c) * scale)
                .filter(|l| l.is_finite())
                .fold(0.0, f64::max)
        });
        Some(Fitted { scale, white })
    }

    /// Tone maps linear colours (for example radiosities, or radiances) to
    /// display-linear values in [0, 1]. The log-average is taken over
    /// `colours` weighted by `weights` (areas), or uniformly without them.
    pub fn map(&self, colours: &[DVec3], weights: Option<&[f64]>) -> Vec<DVec3> {
        match self.fit(colours, weights) {
            Some(f) => colours.iter().map(|&c| f.apply(c)).collect(),
            None => vec![DVec3::ZERO; colours.len()],
        }
    }

    /// Tone maps and encodes to 8-bit sRGB.
    pub fn map_srgb8(&self, colours: &[DVec3], weights: Option<&[f64]>) -> Vec<[u8; 3]> {
        self.map(colours, weights)
            .into_iter()
            .map(|c| [c.x, c.y, c.z].map(|v| (linear_to_srgb(v) * 255.0 + 0.5) as u8))
            .collect()
    }
}
