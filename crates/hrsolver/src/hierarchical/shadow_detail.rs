//! Shadow detail finer than the elements: at given points, the direct
//! light of every link from an emitting surface that no shaft proved open,
//! and of every light link, evaluated afresh at the point (with rays from
//! it) in place of what the link's mean and gradient put there.
//!
//! A link hands its receiver the light it carries on average: inside an
//! element a shadow edge becomes a ramp as wide as the element, and an
//! element whose rays all agreed may still have the edge run across it.
//! The change at a point is `ρ Σ (n · G − H)` over those links, G the
//! link's irradiance vector at the point, H the link's share of the
//! element's linear field there. Points enclosed by back faces (the floor
//! under a box standing on it) are left alone: no light reaches them.

use super::final_gather::{GatherTables, Open, SourceField};

/// Fewest rays a link gets at a point ([`Solver::shadow_detail`]).
const MIN_LINK_RAYS: usize = 1;
/// Points at one site share their light only where their normals are at
/// most about 26° apart ([`Solver::shadow_detail`]): each projects the
/// shared irradiance vectors on its own normal, and past that a source
/// near the horizon of one may lie behind the other's.
pub const SHARED_SITE_COS: f64 = 0.9;
use super::*;

/// [`Solver::shadow_detail`]'s lookups: the final gather's, and per
/// receiver its direct links (CSR: start per element, link ids).
struct ShadowTables {
    gather: GatherTables,
    direct: (Vec<u32>, Vec<u32>),
}

/// What the direct light reaching a point's element saw of its sources
/// ([`Solver::direct_visibility`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DirectVisibility {
    /// Bit 0: a link from an emitting surface or a light link (the
    /// element's own or an ancestor's) had some rays blocked; bit 1: one
    /// had all blocked; bit 2: one had none blocked without a shaft
    /// proving it; bit 3: one of them comes from an emitting surface or a
    /// point or spot light (its light falls off across the receiver).
    pub bits: u8,
    /// A fingerprint of which source saw what: each light and each
    /// emitting surface with the states its links reached. Two elements
    /// lit by four lamps may both have one link blocked and one open
    /// (the same `bits`) with a different lamp blocked; a shadow edge
    /// runs between them.
    pub sources: u64,
}

impl<'a> Solver<'a> {
    /// Per point, what the direct light reaching the element that holds
    /// it saw of its sources ([`DirectVisibility`]). Where neighbouring
    /// elements differ, a shadow edge may pass between them even though
    /// each one's rays agreed.
    pub fn direct_visibility(&self, points: &[GatherPoint]) -> Vec<DirectVisibility> {
        use rayon::prelude::*;
        let tables = self.shadow_tables();
        points
            .par_iter()
            .with_min_len(64)
            .map(|p| self.chain_visibility(p, &tables))
            .collect()
    }

    /// The change in radiosity at each point when its direct links are
    /// evaluated at the point itself (`samples` rays per
    /// link; the sky with that many directions) instead of taken from the
    /// element's field; zero where there are none. Returns the changes in
    /// input order and the rays cast. Deterministic: the same sample
    /// points on each source for every point, whatever the thread count.
    ///
    /// With `near_only` set for a point, only the links whose light falls
    /// off across a receiver are evaluated there (from emitting surfaces,
    /// point and spot lights): where no shadow edge can pass, the sky's and
    /// the sun's point estimates would only add their sampling noise.
    ///
    /// Points with the same `sites` entry (other than `u32::MAX`) stand at
    /// one place: a vertex, or a lattice point on an edge, that several
    /// triangles share. Those whose chains take their direct light from
    /// the same parts of the same sources (a lamp cut differently above
    /// two triangles counts once) and whose normals lie within
    /// [`SHARED_SITE_COS`] of the first one's share its light (its
    /// irradiance vectors, each point projecting them on its own normal),
    /// so a vertex costs its rays once, not once per triangle around it;
    /// each keeps the field of its own element.
    pub fn shadow_detail(
        &self,
        points: &[GatherPoint],
        near_only: &[bool],
        sites: &[u32],
        samples: usize,
        vis: &impl Visibility,
    ) -> (Vec<DVec3>, u64) {
        use rayon::prelude::*;
        let samples = samples.max(1);
        let tables = self.shadow_tables();
        let near = |i: usize| near_only.get(i).copied().unwrap_or(false);
        // Each point's leaf and a fingerprint of the sources its chain takes.
        let found: Vec<Option<(u32, u64)>> = points
            .par_iter()
            .enumerate()
            .with_min_len(64)
            .map(|(i, p)| {
                let (e, _) = self.exact_element(p, &tables)?;
                Some((e, self.chain_sources(e, near(i), &tables)))
            })
            .collect();
        // Group the points of one site (in input order: deterministic).
        let mut reps: Vec<usize> = Vec::new();
        let mut group = vec![u32::MAX; points.len()];
        let mut at_site: std::collections::HashMap<(u32, bool), Vec<u32>> = std::collections::HashMap::new();
        for (i, f) in found.iter().enumerate() {
            let Some((_, sources)) = f else {
                continue;
            };
            let site = sites.get(i).copied().unwrap_or(u32::MAX);
            if site != u32::MAX {
                let groups = at_site.entry((site, near(i))).or_default();
                let n = points[i].normal.normalize_or_zero();
                let same = groups.iter().copied().find(|&g| {
                    let r = reps[g as usize];
                    found[r].as_ref().is_some_and(|(_, s)| s == sources)
                        && points[r].normal.normalize_or_zero().dot(n) >= SHARED_SITE_COS
                });
                if let Some(g) = same {
                    group[i] = g;
                    continue;
                }
                groups.push(reps.len() as u32);
            }
            group[i] = reps.len() as u32;
            reps.push(i);
        }
        drop(at_site);
        let fresh: Vec<(Option<[DVec3; 3]>, u64)> = reps
            .par_iter()
            .with_min_len(16)
            .map(|&r| {
                let leaf = found[r].as_ref().map_or(NONE, |f| f.0);
                self.fresh_light(&points[r], leaf, near(r), samples, vis, &tables)
            })
            .collect();
        let rays = fresh.iter().map(|f| f.1).sum();
        let out: Vec<DVec3> = points
            .par_iter()
            .enumerate()
            .with_min_len(64)
            .map(|(i, p)| {
                let (Some((leaf, _)), Some(g)) = (&found[i], fresh.get(group[i] as usize).and_then(|f| f.0)) else {
                    return DVec3::ZERO;
                };
                self.detail_change(p, *leaf, near(i), g, &tables)
            })
            .collect();
        (out, rays)
    }

    fn shadow_tables(&self) -> ShadowTables {
        // Per receiver, its direct links only: most of an element's links
        // bring reflected light, and walking them all made the walk up
        // each point's chain most of the cost.
        let n_el = self.elements.len();
        let mut start = vec![0u32; n_el + 1];
        let direct: Vec<u32> = (0..self.links.len() as u32)
            .filter(|&i| {
                let l = &self.links[i as usize];
                !l.is_self && !l.proven && self.emits(l.src)
            })
            .collect();
        for &i in &direct {
            start[self.links[i as usize].rcv as usize + 1] += 1;
        }
        for i in 0..n_el {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; direct.len()];
        for &i in &direct {
            let r = self.links[i as usize].rcv as usize;
            list[fill[r] as usize] = i;
            fill[r] += 1;
        }
        ShadowTables {
            gather: GatherTables::new(self),
            direct: (start, list),
        }
    }

    /// Whether a link from `src` brings direct light: the source lies on
    /// an emitting surface.
    fn emits(&self, src: u32) -> bool {
        self.elements[src as usize]
            .surface()
            .is_some_and(|s| self.surfaces[s as usize].emission.max_element() > 0.0)
    }

    /// The deepest element holding point `p`, at `p` itself: unlike the
    /// final gather's vertices, which move into their face first, these
    /// points are already inside the output triangle they belong to, and
    /// a move towards the face's centre could carry one lying near an edge
    /// into the neighbouring element, whose links are not this triangle's.
    fn exact_element(&self, p: &GatherPoint, tables: &ShadowTables) -> Option<(u32, DVec3)> {
        let surf = self.surfaces.get(p.surface as usize)?;
        let &at = tables.gather.faces.face_pos[surf.mesh as usize].get(p.face as usize)?;
        Some((
            self.element_at(self.roots[p.surface as usize], p.surface, at, p.position),
            p.position,
        ))
    }

    fn chain_visibility(&self, p: &GatherPoint, tables: &ShadowTables) -> DirectVisibility {
        let bit = |state: VisibilityState| match state {
            VisibilityState::Partial | VisibilityState::Unknown => 1u8,
            VisibilityState::Hidden => 2,
            VisibilityState::Full => 4,
        };
        let Some((mut e, _)) = self.exact_element(p, tables) else {
            return DirectVisibility::default();
        };
        let mut out = 0u8;
        // (source, what its links saw): the light, or the emitting surface
        // (above every light's index).
        let mut seen: Vec<(u64, u8)> = Vec::new();
        while e != NONE {
            let (start, list) = &tables.direct;
            for &id in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let l = &self.links[id as usize];
                out |= bit(l.state) | 8;
                let surface = self.elements[l.src as usize].surface().unwrap_or(u32::MAX);
                seen.push(((1 << 32) | u64::from(surface), bit(l.state)));
            }
            let (start, list) = &tables.gather.lights_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let ll = &self.light_links[li as usize];
                out |= bit(ll.state);
                seen.push((u64::from(ll.light), bit(ll.state)));
                if matches!(
                    self.light_nodes[ll.light as usize].input,
                    LightInput::Point { .. } | LightInput::Spot { .. }
                ) {
                    out |= 8;
                }
            }
            e = self.elements[e as usize].parent;
        }
        seen.sort_unstable();
        // Each source once, with every state its links saw; then an FNV-1a
        // fingerprint of the list.
        let mut sources = 0u64;
        let mut i = 0;
        while i < seen.len() {
            let (key, mut bits) = seen[i];
            while i + 1 < seen.len() && seen[i + 1].0 == key {
                i += 1;
                bits |= seen[i].1;
            }
            sources = fnv1a(sources, key.to_le_bytes().into_iter().chain([bits]));
            i += 1;
        }
        DirectVisibility { bits: out, sources }
    }

    /// A fingerprint (FNV-1a) of the sources the chain above leaf `e` takes
    /// its direct light from, sorted: its direct links' source elements,
    /// and its light links' lights (above every element's index) but for
    /// the far ones where `near_only`.
    fn chain_sources(&self, mut e: u32, near_only: bool, tables: &ShadowTables) -> u64 {
        let mut out = Vec::new();
        let mut sources = Vec::new();
        while e != NONE {
            let (start, list) = &tables.direct;
            for &id in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                sources.push(self.links[id as usize].src);
            }
            let (start, list) = &tables.gather.lights_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let ll = &self.light_links[li as usize];
                if near_only && !self.light_falls_off(ll.light) {
                    continue;
                }
                out.push((1 << 32) | u64::from(ll.light));
            }
            e = self.elements[e as usize].parent;
        }
        // The part of the sources they cover, canonical: where both
        // children of an element are there, the element stands for them
        // (triangles side by side are linked to one lamp cut differently).
        sources.sort_unstable();
        'merge: loop {
            for (i, &s) in sources.iter().enumerate() {
                let parent = self.elements[s as usize].parent;
                if parent == NONE {
                    continue;
                }
                let sibling = match self.elements[parent as usize].children {
                    [a, b] if a == s => b,
                    [a, b] if b == s => a,
                    _ => continue,
                };
                if sibling == s || sibling == NONE {
                    continue;
                }
                if let Ok(j) = sources.binary_search(&sibling) {
                    let (lo, hi) = (i.min(j), i.max(j));
                    sources.remove(hi);
                    sources.remove(lo);
                    let at = sources.binary_search(&parent).unwrap_or_else(|x| x);
                    sources.insert(at, parent);
                    continue 'merge;
                }
            }
            break;
        }
        out.extend(sources.iter().map(|&s| u64::from(s)));
        out.sort_unstable();
        fnv1a(0xcbf2_9ce4_8422_2325, out.iter().flat_map(|k| k.to_le_bytes()))
    }

    /// Whether a light's light falls off across a receiver (point and spot
    /// lights; not the sun or the sky).
    fn light_falls_off(&self, light: u32) -> bool {
        matches!(
            self.light_nodes[light as usize].input,
            LightInput::Point { .. } | LightInput::Spot { .. }
        )
    }

    /// The irradiance vectors (per channel) that the sources of the chain
    /// above leaf `leaf` bring to point `p`, with rays for visibility, and
    /// the rays cast; `None` where the point is enclosed by back faces (the
    /// floor under a box standing on it): no light reaches it.
    fn fresh_light(
        &self,
        p: &GatherPoint,
        leaf: u32,
        near_only: bool,
        samples: usize,
        vis: &impl Visibility,
        tables: &ShadowTables,
    ) -> (Option<[DVec3; 3]>, u64) {
        let n = p.normal.normalize_or_zero();
        let y = p.position;
        if leaf == NONE {
            return (None, 0);
        }
        // A point enclosed by back faces (the floor under a box standing on
        // it) takes no light: its element's field, extrapolated from the
        // open part, is what the output blends towards, not nothing.
        let (covered, mut rays) = self.covered(vis, y, n, 0);
        if covered {
            return (None, rays);
        }
        let mut sum = [DVec3::ZERO; 3];
        // The links from emitters along the chain, each with its light at
        // the point if nothing were in the way: the rays go to the links by
        // that share (at least MIN_LINK_RAYS each), so that a point under
        // a lamp cut into many patches casts about `samples`, not `samples`
        // per patch.
        let mut direct: Vec<(u32, f64, Option<SourceField>)> = Vec::new();
        let mut e = leaf;
        while e != NONE {
            let (start, list) = &tables.direct;
            for &id in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let l = &self.links[id as usize];
                let field = self.source_field(l.src, y, n, &tables.gather.faces);
                let g = match &field {
                    Some(f) => f.sum,
                    None => {
                        self.source_irradiance(l.src, l.rcv, y, n, MIN_LINK_RAYS, &Open, &tables.gather.faces)
                            .0
                    }
                };
                let w = (0..3).map(|c| n.dot(g[c]).max(0.0)).sum::<f64>();
                direct.push((id, w, field));
            }
            e = self.elements[e as usize].parent;
        }
        let total: f64 = direct.iter().map(|d| d.1).sum();
        for (id, w, field) in &direct {
            let share = if total > 0.0 { w / total } else { 0.0 };
            let k = ((samples as f64 * share).ceil() as usize).clamp(MIN_LINK_RAYS, samples.max(MIN_LINK_RAYS));
            let (g, r) = match field {
                Some(f) => f.visible(self, y, k, vis),
                None => {
                    let l = &self.links[*id as usize];
                    self.source_irradiance(l.src, l.rcv, y, n, k, vis, &tables.gather.faces)
                }
            };
            rays += r;
            for c in 0..3 {
                sum[c] += g[c];
            }
        }
        let mut e = leaf;
        while e != NONE {
            let (start, list) = &tables.gather.lights_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let ll = &self.light_links[li as usize];
                if near_only && !self.light_falls_off(ll.light) {
                    continue;
                }
                let light = &self.light_nodes[ll.light as usize].input;
                let mixed = ll.state == VisibilityState::Partial;
                let (g, r) = self.light_irradiance(light, y, n, samples, vis, false, mixed);
                rays += r;
                for c in 0..3 {
                    sum[c] += g[c];
                }
            }
            e = self.elements[e as usize].parent;
        }
        (Some(sum), rays)
    }

    /// The change at point `p` in leaf `leaf` when its chain's direct light
    /// is `fresh` (irradiance vectors, [`Solver::fresh_light`]) in place of
    /// what the links put there.
    fn detail_change(
        &self,
        p: &GatherPoint,
        leaf: u32,
        near_only: bool,
        fresh: [DVec3; 3],
        tables: &ShadowTables,
    ) -> DVec3 {
        let Some(surf) = self.surfaces.get(p.surface as usize) else {
            return DVec3::ZERO;
        };
        let (n, y) = (p.normal.normalize_or_zero(), p.position);
        let linear = self.settings.linear_push;
        // Per channel, over the links: Σ H (each link's share of the
        // element's linear field there). The field is clipped at zero only
        // as a whole, so the shares are summed unclipped: clipping each one
        // took up to a tenth off the far corners of a wall lit by a nearby
        // cylinder (the per-link fields of a peaked light go below zero
        // there, their sum not).
        let mut held = DVec3::ZERO;
        let mut e = leaf;
        while e != NONE {
            let (start, list) = &tables.direct;
            for &id in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let l = &self.links[id as usize];
                let b = self.source_radiosity(l.src, l.rcv);
                let off = y - self.elements[l.rcv as usize].centroid;
                // Push-pull hands a gradient down only below planar receivers.
                let linear_here = linear && self.is_planar(l.rcv);
                for c in 0..3 {
                    held[c] += n.dot(l.m) * b[c];
                    if linear_here {
                        held[c] += l.grad.dot(off) * b[c];
                    }
                }
            }
            let (start, list) = &tables.gather.lights_in;
            for &li in &list[start[e as usize] as usize..start[e as usize + 1] as usize] {
                let ll = &self.light_links[li as usize];
                if near_only && !self.light_falls_off(ll.light) {
                    continue;
                }
                let off = y - self.elements[ll.rcv as usize].centroid;
                let linear_here = linear && self.is_planar(ll.rcv);
                for c in 0..3 {
                    held[c] += n.dot(ll.e[c]);
                    if linear_here {
                        held[c] += ll.grad[c].dot(off);
                    }
                }
            }
            e = self.elements[e as usize].parent;
        }
        let fresh = DVec3::new(n.dot(fresh[0]), n.dot(fresh[1]), n.dot(fresh[2]));
        // What the output shows changes from the field clipped at zero to
        // the field with the links' shares replaced by their fresh light,
        // clipped likewise; where the element shows a mean instead, the
        // shares alone stand for the field.
        let field = self.held_irradiance(leaf, p, y).unwrap_or(held);
        let delta = DVec3::new(
            (field.x - held.x + fresh.x).max(0.0) - field.x.max(0.0),
            (field.y - held.y + fresh.y).max(0.0) - field.y.max(0.0),
            (field.z - held.z + fresh.z).max(0.0) - field.z.max(0.0),
        );
        surf.reflectance * delta
    }
}

/// `h` folded with `bytes` by FNV-1a (the fingerprints of what a point's
/// chain sees and takes).
fn fnv1a(h: u64, bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes
        .into_iter()
        .fold(h, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}
