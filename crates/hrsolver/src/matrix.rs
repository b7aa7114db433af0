//! The reference solver: full-matrix radiosity over planar patches, solved by
//! Gauss–Seidel iteration. O(n²) memory and time, so for small scenes only;
//! tests and the speed/accuracy measurements compare the hierarchical solver
//! against it.
//!
//! Form factors are exact in the source (the polygon's irradiance vector in
//! closed form) and sampled over the receiver, with one visibility ray per
//! receiver sample. Rows sum to one inside a closed convex enclosure, up to
//! rounding.

use glam::DVec3;
use rayon::prelude::*;

use crate::sampling::{halton4, Polygon};
use crate::transfer::{clipped_irradiance_vector, Visibility};

/// A planar patch with its material.
#[derive(Clone, Debug)]
pub struct Patch {
    /// The geometry.
    pub polygon: Polygon,
    /// Diffuse reflectance per channel, in [0, 1).
    pub reflectance: DVec3,
    /// Emitted exitance per channel, W/m² (π × emitted radiance).
    pub emission: DVec3,
}

/// Dense form factors: `f[i * n + j]` is F from patch i to patch j.
#[derive(Clone, Debug)]
pub struct FormFactors {
    /// Number of patches.
    pub n: usize,
    /// Row-major values.
    pub f: Vec<f32>,
}

impl FormFactors {
    /// F from i to j.
    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.f[i * self.n + j]
    }

    /// Σ_j F_ij: 1 for a patch inside a closed scene.
    pub fn row_sum(&self, i: usize) -> f64 {
        self.f[i * self.n..(i + 1) * self.n].iter().map(|&x| x as f64).sum()
    }
}

/// Computes all form factors with `samples` receiver points per patch.
pub fn form_factors(patches: &[Patch], samples: usize, vis: &impl Visibility) -> FormFactors {
    let n = patches.len();
    let samples = samples.max(1);
    let rows: Vec<Vec<f32>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let pi = &patches[i].polygon;
            let pts: Vec<(DVec3, DVec3)> = (0..samples)
                .map(|k| {
                    let h = halton4(k as u64);
                    (pi.sample(h[0], h[1]), DVec3::new(h[2], h[3], 0.0))
                })
                .collect();
            (0..n)
                .map(|j| {
                    if i == j {
                        return 0.0;
                    }
                    let pj = &patches[j].polygon;
                    let mut acc = 0.0;
                    for (y, h) in &pts {
                        let phi = clipped_irradiance_vector(*y, pi.normal, pj);
                        let f = pi.normal.dot(phi);
                        if f <= 0.0 {
                            continue;
                        }
                        if vis.visible(pj.sample(h.x, h.y), *y) {
                            acc += f;
                        }
                    }
                    (acc / samples as f64) as f32
                })
                .collect()
        })
        .collect();
    FormFactors { n, f: rows.concat() }
}

/// The converged solution.
#[derive(Clone, Debug)]
pub struct MatrixSolution {
    /// Radiosity (exitance) per patch and channel.
    pub radiosity: Vec<DVec3>,
    /// Gauss–Seidel sweeps run.
    pub iterations: usize,
    /// Largest change in the last sweep, relative to the largest radiosity.
    pub residual: f64,
}

/// Solves `B_i = E_i + ρ_i Σ_j F_ij B_j` by Gauss–Seidel until the largest
/// relative change in a sweep falls below `tolerance`, or `max_sweeps`.
pub fn solve_gauss_seidel(patches: &[Patch], ff: &FormFactors, tolerance: f64, max_sweeps: usize) -> MatrixSolution {
    let n = patches.len();
    let mut b: Vec<DVec3> = patches.iter().map(|p| p.emission).collect();
    let mut iterations = 0;
    let mut residual = f64::INFINITY;
    while iterations < max_sweeps && residual > tolerance {
        iterations += 1;
        let mut max_change = 0.0f64;
        for i in 0..n {
            let row = &ff.f[i * n..(i + 1) * n];
            let mut gathered = DVec3::ZERO;
            for (j, &f) in row.iter().enumerate() {
                if f != 0.0 {
                    gathered += b[j] * f as f64;
                }
            }
            let new = patches[i].emission + patches[i].reflectance * gathered;
            max_change = max_change.max((new - b[i]).abs().max_element());
            b[i] = new;
        }
        let scale = b
            .iter()
            .map(|x| x.max_element())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        residual = max_change / scale;
    }
    MatrixSolution {
        radiosity: b,
        iterations,
        residual,
    }
}

/// Power balance of a solution: `(emitted, absorbed)` per channel, where
/// absorbed is `Σ (1 − ρ) A H` with H the gathered irradiance. Equal in a
/// closed scene.
pub fn power_balance(patches: &[Patch], ff: &FormFactors, sol: &MatrixSolution) -> (DVec3, DVec3) {
    let n = patches.len();
    let mut emitted = DVec3::ZERO;
    let mut absorbed = DVec3::ZERO;
    for (i, p) in patches.iter().enumerate() {
        let h: DVec3 = (0..n).map(|j| sol.radiosity[j] * ff.get(i, j) as f64).sum();
        emitted += p.emission * p.polygon.area;
        absorbed += (DVec3::ONE - p.reflectance) * h * p.polygon.area;
    }
    (emitted, absorbed)
}

/// Progressive refinement ("shooting", Cohen et al. 1988) over the same
/// form factors: repeatedly shoot the patch with the most unshot power,
/// until the unshot power is below `tolerance` of the emitted power or after
/// `max_shots`. Converges to the same solution as [`solve_gauss_seidel`], and
/// gives a usable picture after a few shots.
pub fn solve_shooting(patches: &[Patch], ff: &FormFactors, tolerance: f64, max_shots: usize) -> MatrixSolution {
    let n = patches.len();
    let mut b: Vec<DVec3> = patches.iter().map(|p| p.emission).collect();
    let mut unshot = b.clone();
    let power = |i: usize, u: &[DVec3]| u[i].element_sum() * patches[i].polygon.area;
    let emitted: f64 = (0..n).map(|i| power(i, &unshot)).sum::<f64>().max(f64::MIN_POSITIVE);
    let mut shots = 0;
    let mut residual = 1.0;
    while shots < max_shots {
        // Deterministic choice: the largest unshot power, lowest index on ties.
        let (i, p) = (0..n)
            .map(|i| (i, power(i, &unshot)))
            .fold((0, -1.0), |a, x| if x.1 > a.1 { x } else { a });
        residual = p.max(0.0) / emitted;
        if residual <= tolerance {
            break;
        }
        let shoot = unshot[i];
        unshot[i] = DVec3::ZERO;
        for j in 0..n {
            // Reciprocity: F_ji = F_ij A_i / A_j; the full matrix has both.
            let f = ff.get(j, i) as f64;
            if f == 0.0 {
                continue;
            }
            let d = patches[j].reflectance * shoot * f;
            b[j] += d;
            unshot[j] += d;
        }
        shots += 1;
    }
    MatrixSolution {
        radiosity: b,
        iterations: shots,
        residual,
    }
}
