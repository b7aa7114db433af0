//! The energy audit of a solution: how much light was put in, and how
//! much the surfaces absorb, the scene lets escape, and back faces swallow.
//! A solution that keeps its energy balances these within the noise of the
//! escape estimate; light that the hierarchy loses (pushed where no link
//! carries it out, or never linked) shows as an imbalance.

use glam::DVec3;

use super::{LightInput, Link, Solver, NONE};
use crate::sampling::{halton4, radical_inverse};
use crate::transfer::Visibility;

/// Where a solution's light goes, summed over the RGB channels (power in
/// the scene's units: radiosity × area).
///
/// | field | meaning |
/// |---|---|
/// | `emitted` | light put in: the surfaces' emission (their open part), the full power of point and spot lights, and what the sun and the sky deliver onto the surfaces directly |
/// | `absorbed` | absorbed by the surfaces: Σ over the leaves of (1 − ρ) × irradiance × open area |
/// | `escaped` | estimated with rays: light leaving the scene, from the surfaces (by their outgoing power) and from point and spot lights |
/// | `to_back_faces` | estimated with the same rays: light that reaches the back of a surface (one-sided surfaces absorb it) |
/// | `imbalance` | (emitted − absorbed − escaped − to_back_faces) / emitted |
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct EnergyAudit {
    /// Light put in.
    pub emitted: f64,
    /// Light the surfaces absorb.
    pub absorbed: f64,
    /// Light that leaves the scene (estimated).
    pub escaped: f64,
    /// Light that reaches back faces (estimated).
    pub to_back_faces: f64,
    /// The share of `emitted` unaccounted for (negative: more comes out than went in).
    pub imbalance: f64,
    /// Rays the escape estimate cast.
    pub rays: u64,
    /// What the light links of point and spot lights deliver to the
    /// surfaces (their front sides), against those lights' power in
    /// `emitted`: the direct light's own balance.
    #[cfg_attr(feature = "serde", serde(default))]
    pub direct_delivered: f64,
    /// The power of the point and spot lights.
    #[cfg_attr(feature = "serde", serde(default))]
    pub direct_emitted: f64,
}

/// What a ray from a surface or light meets first.
#[derive(Clone, Copy, PartialEq)]
enum Fate {
    Escapes,
    BackFace,
    Front,
}

fn fate(vis: &impl Visibility, origin: DVec3, dir: DVec3, far: f64) -> Fate {
    match vis.first_hit_is_back(origin, dir, far) {
        None => Fate::Escapes,
        Some(true) => Fate::BackFace,
        Some(false) => Fate::Front,
    }
}

/// A cosine-distributed direction about unit `n` from two numbers.
fn cosine_dir(n: DVec3, a: f64, b: f64) -> DVec3 {
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    let r = a.sqrt();
    let phi = std::f64::consts::TAU * b;
    (u * (r * phi.cos()) + v * (r * phi.sin()) + n * (1.0 - a).max(0.0).sqrt()).normalize()
}

impl Solver<'_> {
    /// The energy audit of the current solution. `rays` bounds the rays
    /// the escape estimate casts (half from the surfaces, chosen by their
    /// outgoing power, half from point and spot lights); its relative
    /// noise is about 1/√rays of the escaping share. The estimate needs a
    /// [`Visibility`] that reports hits ([`Visibility::first_hit_is_back`]):
    /// with the default, every ray escapes.
    pub fn energy_audit(&self, vis: &impl Visibility, rays: usize) -> EnergyAudit {
        use rayon::prelude::*;
        let mut audit = EnergyAudit::default();
        // Leaves: absorbed power, and sent power for picking ray origins.
        let mut leaves = Vec::new();
        let mut sent_cdf = Vec::new();
        let mut sent = 0.0;
        for (i, el) in self.elements.iter().enumerate() {
            let Some(surface) = el.surface() else { continue };
            if el.children[0] != NONE {
                continue;
            }
            let surf = &self.surfaces[surface as usize];
            let h = self.leaf_irradiance(i as u32);
            for c in 0..3 {
                audit.absorbed += (1.0 - surf.reflectance[c]) * h[c] * el.area * el.live;
            }
            audit.emitted += surf.emission.element_sum() * el.area * el.live;
            let b = el.radiosity.element_sum() * el.area * el.live;
            if b > 0.0 && el.live > 0.0 {
                sent += b;
                leaves.push(i as u32);
                sent_cdf.push(sent);
            }
        }
        // Lights: point and spot lights put in their whole power; the sun
        // and the sky what reaches the surfaces directly.
        let mut punctual = Vec::new();
        for (li, light) in self.lights.iter().enumerate() {
            match *light {
                LightInput::Point { position, intensity } => {
                    let power = 4.0 * std::f64::consts::PI * intensity.element_sum();
                    audit.emitted += power;
                    audit.direct_emitted += power;
                    punctual.push((li, position, power));
                }
                LightInput::Spot {
                    position, intensity, ..
                } => {
                    // ∫ falloff dω over the sphere, by the cosine to the axis.
                    let steps = 256;
                    let axis = match *light {
                        LightInput::Spot { direction, .. } => direction,
                        _ => unreachable!(),
                    };
                    let solid: f64 = (0..steps)
                        .map(|k| {
                            let c = -1.0 + 2.0 * (k as f64 + 0.5) / steps as f64;
                            let to_light = -(axis * c + axis.any_orthonormal_vector() * (1.0 - c * c).max(0.0).sqrt());
                            light.falloff(to_light) * std::f64::consts::TAU * 2.0 / steps as f64
                        })
                        .sum();
                    let power = solid * intensity.element_sum();
                    audit.emitted += power;
                    audit.direct_emitted += power;
                    punctual.push((li, position, power));
                }
                LightInput::Directional { .. } | LightInput::Sky { .. } => {
                    for l in self.light_links.iter().filter(|l| l.light as usize == li) {
                        let r = &self.elements[l.rcv as usize];
                        for c in 0..3 {
                            audit.emitted += r.sum_normal.dot(l.e[c]).max(0.0) * r.live;
                        }
                    }
                }
            }
        }
        for l in &self.light_links {
            if matches!(
                self.light_nodes[l.light as usize].input,
                LightInput::Point { .. } | LightInput::Spot { .. }
            ) {
                let r = &self.elements[l.rcv as usize];
                for c in 0..3 {
                    audit.direct_delivered += r.sum_normal.dot(l.e[c]).max(0.0) * r.live;
                }
            }
        }
        // Rays from the surfaces, by outgoing power: from one of the leaf's
        // open receiver samples, cosine-distributed about its face.
        let surface_rays = if punctual.is_empty() { rays } else { rays / 2 };
        let n_samples = self.settings.samples.clamp(1, super::PROBED_SAMPLES);
        let fates: Vec<Fate> = (0..surface_rays)
            .into_par_iter()
            .with_min_len(256)
            .filter_map(|i| {
                let (a, b, c) = (
                    radical_inverse(i as u64 + 1, 2),
                    radical_inverse(i as u64 + 1, 3),
                    radical_inverse(i as u64 + 1, 5),
                );
                let pick = a * sent;
                let leaf = leaves[sent_cdf
                    .partition_point(|&s| s < pick)
                    .min(leaves.len().checked_sub(1)?)];
                let el = &self.elements[leaf as usize];
                let open: Vec<usize> = (0..n_samples).filter(|&k| el.dead >> k & 1 == 0).collect();
                let k = *open.get(((b * open.len() as f64) as usize).min(open.len().checked_sub(1)?))?;
                let h = halton4(k as u64);
                let (y, ny) = self.sample_point(leaf, h[2], h[3]);
                let d = cosine_dir(ny, c, radical_inverse(i as u64 + 1, 7));
                Some(fate(vis, y, d, self.far))
            })
            .collect();
        let share = |f: &[Fate], which: Fate| {
            if f.is_empty() {
                0.0
            } else {
                f.iter().filter(|&&x| x == which).count() as f64 / f.len() as f64
            }
        };
        audit.escaped += sent * share(&fates, Fate::Escapes);
        audit.to_back_faces += sent * share(&fates, Fate::BackFace);
        audit.rays += fates.len() as u64;
        // Rays from point and spot lights, uniform over the sphere, weighed
        // by the fall-off.
        let per_light = (rays - surface_rays) / punctual.len().max(1);
        for &(li, position, power) in &punctual {
            let light = self.lights[li];
            let results: Vec<(f64, Fate)> = (0..per_light)
                .into_par_iter()
                .with_min_len(256)
                .map(|i| {
                    let (a, b) = (radical_inverse(i as u64 + 1, 2), radical_inverse(i as u64 + 1, 3));
                    let z = 1.0 - 2.0 * a;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let phi = std::f64::consts::TAU * b;
                    let d = DVec3::new(r * phi.cos(), r * phi.sin(), z);
                    (light.falloff(-d), fate(vis, position, d, self.far))
                })
                .collect();
            let total: f64 = results.iter().map(|r| r.0).sum();
            if total > 0.0 {
                let of = |which: Fate| results.iter().filter(|r| r.1 == which).map(|r| r.0).sum::<f64>() / total;
                audit.escaped += power * of(Fate::Escapes);
                audit.to_back_faces += power * of(Fate::BackFace);
            }
            audit.rays += results.len() as u64;
        }
        audit.imbalance = (audit.emitted - audit.absorbed - audit.escaped - audit.to_back_faces)
            / audit.emitted.abs().max(f64::MIN_POSITIVE);
        audit
    }
}

/// One leaf's share of [`Solver::uniform_transport`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeafTransport {
    /// Its solver surface.
    pub surface: u32,
    /// Its open area (area times the part light can reach).
    pub area: f64,
    /// The centre of its bounding box.
    pub centre: DVec3,
    /// The irradiance its links and its ancestors' bring it, over the
    /// radiosity every surface was given: 1 in a sealed scene.
    pub carried: f64,
}

impl Solver<'_> {
    /// A check of the links themselves, whatever the light: every element
    /// is given radiosity 1, the links gather it once (light links left
    /// out) and push-pull takes it down to the leaves. In a sealed scene
    /// (nothing escapes, no back face in view) every leaf then receives
    /// exactly 1, since the form factors from any point sum to one; where
    /// a leaf reads less, its links lose light, where more they make it
    /// up. The solver's own state is put back afterwards. Leaves covered
    /// all over are left out. (docs/vector-radiosity.md, *Energy audit*.)
    pub fn uniform_transport(&mut self) -> Vec<LeafTransport> {
        self.uniform_carried()
            .into_iter()
            .map(|(e, carried)| {
                let el = &self.elements[e as usize];
                LeafTransport {
                    surface: el.surface().unwrap_or(0),
                    area: el.area * el.live,
                    centre: el.centre,
                    carried,
                }
            })
            .collect()
    }

    /// [`Solver::uniform_transport`]'s carried share per open leaf: (element, share).
    pub(super) fn uniform_carried(&mut self) -> Vec<(u32, f64)> {
        let saved = self.elements.clone();
        let lights = std::mem::take(&mut self.light_links);
        for el in &mut self.elements {
            el.radiosity = DVec3::ONE;
            el.power = [el.live_sum_normal; 3];
            el.b_max = DVec3::ONE;
            el.b_min = DVec3::ONE;
        }
        self.gather();
        self.push_pull();
        let mut out = Vec::new();
        for (i, el) in self.elements.iter().enumerate() {
            if el.surface().is_none() || el.children[0] != NONE || el.live <= 0.0 {
                continue;
            }
            out.push((i as u32, self.leaf_irradiance(i as u32).x));
        }
        self.elements = saved;
        self.light_links = lights;
        out
    }

    /// One transport pass: leaves that, with every element at radiosity 1,
    /// receive more than `1 + excess` get light their links make up (form
    /// factors never sum above one), most often from links into their
    /// ancestors, whose mean push-pull hands them (a corner's leaf sees
    /// less of the far walls than its parents do). Every link into a
    /// strict ancestor of such a leaf is pushed one level down, to the
    /// receiver's children. Returns whether any link moved.
    pub(super) fn refine_transport(&mut self, excess: f64, vis: &impl Visibility) -> bool {
        let carried = self.uniform_carried();
        let mut mark = vec![false; self.elements.len()];
        let mut any = false;
        for &(e, c) in &carried {
            if c > 1.0 + excess {
                any = true;
                let mut a = self.elements[e as usize].parent;
                while a != NONE && !mark[a as usize] {
                    mark[a as usize] = true;
                    a = self.elements[a as usize].parent;
                }
            }
        }
        if !any {
            return false;
        }
        // The links to move and the pairs that replace them, in link order.
        let mut moved = vec![false; self.links.len()];
        let mut pending: Vec<(u32, u32, bool)> = Vec::new();
        for (i, l) in self.links.iter().enumerate() {
            let r = &self.elements[l.rcv as usize];
            // (A volume cluster's links go to its children too: the light
            // a surface's root inherits from them reaches its leaves.)
            if l.is_self || !mark[l.rcv as usize] || r.children[0] == NONE {
                continue;
            }
            moved[i] = true;
            for c in r.children {
                if self.may_exchange(l.src, c) {
                    pending.push((l.src, c, l.proven));
                }
            }
        }
        let kept_count = moved.iter().filter(|&&m| !m).count();
        let total = kept_count + pending.len() + self.light_links.len();
        if pending.is_empty() || total > self.settings.max_links || self.over_memory(total) {
            // Nothing to move, or no room for the new links: no pass.
            if !pending.is_empty() {
                self.stats.budget_hit = true;
            }
            return false;
        }
        let mut kept: Vec<Link> = Vec::with_capacity(total);
        for (l, m) in std::mem::take(&mut self.links).into_iter().zip(&moved) {
            if !m {
                kept.push(l);
            }
        }
        let mut new = self.new_links(&pending, true, vis);
        self.cast_deferred(&mut new, vis);
        kept.extend(new);
        self.links = kept;
        true
    }
}
