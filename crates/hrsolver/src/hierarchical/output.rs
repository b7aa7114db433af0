//! The solution as output: per-face radiosity and corner fields, the
//! refined output mesh of a surface, and sizes (links, elements, memory).

use super::*;

impl<'a> Solver<'a> {
    /// Radiosity of every face of surface `s`, resolved per face from the
    /// deepest element holding it: `b = e + ρ (n_face · E)⁺`, so a cluster's
    /// irradiance vector shades each of its faces by its own orientation.
    /// Returned as `(face index, area-weighted normal, radiosity)`, sorted
    /// by face index.
    pub fn face_radiosity(&self, s: usize) -> Vec<(u32, DVec3, DVec3)> {
        self.face_values(s)
            .into_iter()
            .map(|(f, sn, b, _, _)| (f, sn, b))
            .collect()
    }

    /// [`Solver::face_radiosity`] with the radiosity at each face's three
    /// corners too (in the order of its vertices): the leaf's linear field
    /// (its mean and gradient) evaluated there, with the face's own normal.
    /// A face refined into patches takes its mean at every corner (its
    /// patches' own corners are in [`Solver::refined_surface`]).
    pub fn face_corners(&self, s: usize) -> Vec<FaceCorners> {
        self.face_values(s)
            .into_iter()
            .map(|(face, _, _, corners, live)| FaceCorners { face, corners, live })
            .collect()
    }

    /// Per face: index, S, radiosity at its centroid and at its corners,
    /// and the open share of its leaf.
    pub(super) fn face_values(&self, s: usize) -> Vec<(u32, DVec3, DVec3, [DVec3; 3], f64)> {
        let surf = self.surfaces[s];
        let mesh = &self.meshes[surf.mesh as usize];
        let cof = cofactor(&surf.world_from_object);
        let mut out = Vec::new();
        let mut stack = vec![self.roots[s]];
        while let Some(e) = stack.pop() {
            let el = &self.elements[e as usize];
            let Some((_, node)) = el.face() else { continue };
            if let (NodeRef::Face(f), true) = (node, el.children[0] != NONE) {
                // Refined into patches: the mean over them (push-pull's).
                out.push((f, el.sum_normal, el.radiosity, [el.radiosity; 3], el.live));
                continue;
            }
            if el.children[0] != NONE {
                stack.extend(el.children);
                continue;
            }
            // Each face takes the leaf's linear field at its centroid (the
            // gradient about the faces' area centroid, `Element::centroid`:
            // their mean is the leaf's).
            let faces = mesh.clusters.faces(node);
            let geo: Vec<(DVec3, DVec3, [DVec3; 3])> = faces
                .iter()
                .map(|&f| {
                    let [a, b, c] = mesh.triangles[f as usize].map(|v| mesh.positions[v as usize].as_dvec3());
                    let corners = [a, b, c].map(|p| surf.world_from_object.transform_point3(p));
                    let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
                    (cof * ((b - a).cross(c - a) * 0.5), centroid, corners)
                })
                .collect();
            let mean_centre = el.centroid;
            let grad = if self.settings.linear_push && self.is_planar(e) {
                el.irradiance_grad
            } else {
                [DVec3::ZERO; 3]
            };
            for (&f, &(sn, centroid, corners)) in faces.iter().zip(&geo) {
                let area = sn.length().max(f64::MIN_POSITIVE);
                let on = DVec3::new(
                    sn.dot(el.irradiance[0]) / area,
                    sn.dot(el.irradiance[1]) / area,
                    sn.dot(el.irradiance[2]) / area,
                );
                let at = |p: DVec3| field_radiosity(&surf, el, on, &grad, p - mean_centre, sn / area);
                out.push((f, sn, at(centroid), corners.map(at), el.live));
            }
        }
        // In face order, whatever the refinement: outputs built from this
        // keep one vertex layout across settings and re-solves.
        out.sort_unstable_by_key(|x| x.0);
        out
    }

    /// The output mesh of surface `s` where refinement went below its input
    /// triangles; `None` where it did not (use [`Solver::face_radiosity`]).
    pub fn refined_surface(&self, s: usize) -> Option<RefinedSurface> {
        let sp = self.patches.get(s)?.as_ref()?;
        if sp.mesh.leaf_count() == sp.mesh.triangle_count() {
            return None;
        }
        let surf = self.surfaces[s];
        let mesh = &self.meshes[surf.mesh as usize];
        let cof = cofactor(&surf.world_from_object);
        let faces: std::collections::HashMap<u32, (DVec3, [DVec3; 3], f64)> = self
            .face_values(s)
            .into_iter()
            .map(|(f, _, b, c, l)| (f, (b, c, l)))
            .collect();
        let first_new = mesh.positions.len() as u32;
        let n_in = sp.mesh.input_vertex_count() as u32;
        let map = |v: u32| sp.mesh.input_vertex(v).unwrap_or(first_new + (v - n_in));
        let tri = sp.mesh.triangulate();
        let mut triangles: Vec<OutputTriangle> = tri
            .triangles
            .iter()
            .zip(&tri.patch)
            .map(|(t, &leaf)| {
                let pa = &sp.mesh.patches()[leaf as usize];
                let face = mesh.clusters.face_order[(sp.first + pa.triangle) as usize];
                let e = sp.element.get(leaf as usize).copied().unwrap_or(NONE);
                let [a, b, c] = t.map(|v| sp.mesh.position(v));
                let (radiosity, corners, live) = if e != NONE && leaf >= sp.mesh.triangle_count() as u32 {
                    let el = &self.elements[e as usize];
                    let n = el.sum_normal.normalize_or_zero();
                    let g = if self.settings.linear_push {
                        el.irradiance_grad
                    } else {
                        [DVec3::ZERO; 3]
                    };
                    let on = projected(el, n);
                    let at = |p: DVec3| {
                        field_radiosity(
                            &surf,
                            el,
                            on,
                            &g,
                            surf.world_from_object.transform_point3(p) - el.centre,
                            n,
                        )
                    };
                    (el.radiosity, [a, b, c].map(at), el.live)
                } else {
                    match faces.get(&face) {
                        Some(&(mean, fc, live)) => {
                            // The input face's corner field at each vertex
                            // (t-vertices on its sides included).
                            let tri = mesh.triangles[face as usize].map(|v| mesh.positions[v as usize].as_dvec3());
                            let at = |p: DVec3| {
                                let w = crate::sampling::barycentric(p, tri);
                                fc[0] * w.x + fc[1] * w.y + fc[2] * w.z
                            };
                            (mean, [a, b, c].map(at), live)
                        }
                        None => (surf.emission, [surf.emission; 3], 1.0),
                    }
                };
                OutputTriangle {
                    face,
                    vertices: t.map(map),
                    sum_normal: cof * ((b - a).cross(c - a) * 0.5),
                    radiosity,
                    corners,
                    live,
                }
            })
            .collect();
        triangles.sort_by_key(|t| t.face);
        Some(RefinedSurface {
            first_new_vertex: first_new,
            new_positions: (n_in..sp.mesh.vertex_count() as u32)
                .map(|v| sp.mesh.position(v))
                .collect(),
            triangles,
            leaves: sp.mesh.leaf_count(),
            t_vertices: sp.mesh.t_vertex_count(),
        })
    }

    /// Area-weighted mean radiosity of surface `s`.
    pub fn surface_radiosity(&self, s: usize) -> DVec3 {
        self.elements[self.roots[s] as usize].radiosity
    }

    #[doc(hidden)]
    pub fn debug_face_chain(&self, s: usize, f: u32) -> String {
        use std::fmt::Write;
        let mesh = &self.meshes[self.surfaces[s].mesh as usize];
        let pos = mesh.clusters.face_order.iter().position(|&x| x == f).unwrap() as u32;
        let mut e = self.roots[s];
        let mut chain = vec![e];
        while self.elements[e as usize].children[0] != NONE {
            let kids = self.elements[e as usize].children;
            let Some(k) = kids.into_iter().find(|&c| {
                self.elements[c as usize]
                    .face()
                    .is_some_and(|(_, node)| mesh.clusters.face_range(node).contains(&pos))
            }) else {
                break;
            };
            e = k;
            chain.push(e);
        }
        let leaf = *chain.last().unwrap();
        let lp = self.source_faces(leaf).unwrap();
        let n = self.elements[leaf as usize].sum_normal.normalize_or_zero();
        let mut out = String::new();
        let (mut total, mut total_leaf) = (0.0, 0.0);
        for &e in &chain {
            for l in self.links.iter().filter(|l| l.rcv == e) {
                let f = n.dot(l.m);
                // The source's form factor from the leaf: mean over 4096 points of the leaf.
                let mut acc = 0.0;
                let m = 4096;
                for k in 0..m {
                    let h = crate::sampling::halton4(k as u64);
                    let y = lp[0].sample(h[0], h[1]);
                    let phi = match self.source_faces(l.src) {
                        Some(sp) => sp.iter().map(|p| clipped_irradiance_vector(y, n, p)).sum::<DVec3>(),
                        None => match self.elements[l.src as usize].face() {
                            Some((su, node)) => self.cluster_vector(su, node, y, n),
                            None => DVec3::ZERO,
                        },
                    };
                    acc += n.dot(phi).max(0.0);
                }
                let fl = acc / m as f64;
                total += f;
                total_leaf += fl;
                let _ = writeln!(out, "  rcv {e} src {}: F {f:.5} from the leaf {fl:.5}", l.src);
            }
        }
        let _ = writeln!(out, "chain sum {total:.5}, as seen from the leaf {total_leaf:.5}");
        out
    }

    /// Number of links (between elements, and from lights).
    pub fn link_count(&self) -> usize {
        self.links.len() + self.light_links.len()
    }

    /// Whether elements plus `links` links (of either kind) would exceed
    /// the memory budget (a refinement opens at most two elements).
    pub(super) fn over_memory(&self, links: usize) -> bool {
        use std::mem::size_of;
        let need = self.fixed_bytes
            + self.patch_bytes
            + (self.elements.len() + 2) * size_of::<Element>()
            + links * size_of::<Link>().max(size_of::<LightLink>());
        need > self.settings.max_bytes
    }

    /// Bytes the solver holds: elements, links, light links, the per-face
    /// area tables used for sampling, and the volume tables.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.elements.capacity() * size_of::<Element>()
            + self.links.capacity() * size_of::<Link>()
            + self.light_links.capacity() * size_of::<LightLink>()
            + self.fixed_bytes
            + self.patch_bytes
    }

    /// The tables that do not grow while solving.
    pub(super) fn tables_bytes(&self) -> usize {
        use std::mem::size_of;
        self.cdf.iter().map(|c| c.capacity() * 8).sum::<usize>()
            + self.occluders.capacity() * size_of::<OccluderNode>()
            + self.vol_boxes.capacity() * size_of::<Box3>()
            + (self.vol_range.capacity() + self.vol_order.capacity() + self.vol_cdf.capacity()) * 8
            + self.roots.capacity() * 4
    }

    /// Number of elements created.
    pub fn element_count(&self) -> usize {
        self.elements.len()
    }
}

/// The light of a fold's link to itself at `el` on a face of unit normal `n`
/// ([`Element::irradiance_self`]), per channel.
/// An element's irradiance vectors projected on unit normal `n`, per channel.
pub(super) fn projected(el: &Element, n: DVec3) -> DVec3 {
    DVec3::new(
        n.dot(el.irradiance[0]),
        n.dot(el.irradiance[1]),
        n.dot(el.irradiance[2]),
    )
}

/// The radiosity of a leaf's linear irradiance field at a point `shift` from
/// the field's centre: `on` (its irradiance projected on the face there,
/// per channel) plus the gradient's share, never below zero, plus the
/// fold's own light on unit normal `n`.
pub(super) fn field_radiosity(
    surf: &SurfaceInput,
    el: &Element,
    on: DVec3,
    grad: &[DVec3; 3],
    shift: DVec3,
    n: DVec3,
) -> DVec3 {
    let h = DVec3::new(
        (on.x + grad[0].dot(shift)).max(0.0),
        (on.y + grad[1].dot(shift)).max(0.0),
        (on.z + grad[2].dot(shift)).max(0.0),
    ) + self_light(el, n);
    surf.emission + surf.reflectance * h
}

pub(super) fn self_light(el: &Element, n: DVec3) -> DVec3 {
    let own = &el.irradiance_self;
    DVec3::new(n.dot(own[0]).max(0.0), n.dot(own[1]).max(0.0), n.dot(own[2]).max(0.0))
}
