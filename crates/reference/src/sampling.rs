//! Random numbers and the few sampling maps the path tracer needs, written
//! here (the solver draws from a Halton sequence of its own).

use glam::DVec3;

/// PCG-XSH-RR 32 (O'Neill), two outputs per f64: small, fast, and the same
/// sequence on every machine. One stream per (seed, stream) pair.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    /// A generator for `seed` on stream `stream` (for example a point's index).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = Rng {
            state: 0,
            inc: (stream << 1) | 1,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(seed ^ 0x853c_49e6_748f_ea9b);
        r.next_u32();
        r
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn f64(&mut self) -> f64 {
        let hi = (self.next_u32() as u64) << 21;
        let lo = (self.next_u32() >> 11) as u64;
        ((hi | lo) as f64) * (1.0 / (1u64 << 53) as f64)
    }
}

/// An orthonormal basis (t, b) around unit `n` (Duff et al. 2017).
pub fn basis(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

/// A direction about unit `n` with density cos θ / π (Malley: a uniform
/// disk point lifted onto the hemisphere).
pub fn cosine_hemisphere(n: DVec3, u1: f64, u2: f64) -> DVec3 {
    let r = u1.sqrt();
    let phi = std::f64::consts::TAU * u2;
    let (t, b) = basis(n);
    let z = (1.0 - u1).max(0.0).sqrt();
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

/// A uniform direction on the unit sphere.
pub fn uniform_sphere(u1: f64, u2: f64) -> DVec3 {
    let z = 1.0 - 2.0 * u1;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f64::consts::TAU * u2;
    DVec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Barycentric weights of a uniform point on a triangle.
pub fn triangle(u1: f64, u2: f64) -> (f64, f64) {
    let s = u1.sqrt();
    (1.0 - s, s * (1.0 - u2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_directions_have_the_right_mean_cosine() {
        // E[cos θ] under cos θ / π is 2/3.
        let mut r = Rng::new(1, 2);
        let n = DVec3::new(0.3, -0.5, 0.8).normalize();
        let k = 200_000;
        let mean: f64 = (0..k)
            .map(|_| cosine_hemisphere(n, r.f64(), r.f64()).dot(n))
            .sum::<f64>()
            / k as f64;
        assert!((mean - 2.0 / 3.0).abs() < 3e-3, "{mean}");
    }

    #[test]
    fn the_generator_is_uniform_and_streams_differ() {
        let mut a = Rng::new(9, 0);
        let mut b = Rng::new(9, 1);
        let k = 100_000;
        let mean: f64 = (0..k).map(|_| a.f64()).sum::<f64>() / k as f64;
        assert!((mean - 0.5).abs() < 5e-3);
        assert_ne!(a.next_u32(), b.next_u32());
    }
}
