//! The hierarchy validator: run it after every build in tests.

use glam::Vec3;

use crate::build::dual_graph;
use crate::{FaceClusters, NodeRef};

impl FaceClusters {
    /// Panics with a description of the first violated invariant.
    /// See [`FaceClusters::check_well_formed`].
    pub fn assert_well_formed(&self, positions: &[Vec3], triangles: &[[u32; 3]], materials: Option<&[u32]>) {
        if let Err(e) = self.check_well_formed(positions, triangles, materials) {
            panic!("face-cluster hierarchy is malformed: {e}");
        }
    }

    /// Checks every invariant:
    /// - `face_order` is a permutation of all faces and `face_position` its inverse;
    /// - each node's faces are the disjoint union of its children's
    ///   (adjacent ranges that cover it), children precede parents, and each
    ///   node has exactly one parent or is a surface root;
    /// - every cluster is connected in the dual graph and has one material;
    /// - every box contains its faces' vertices;
    /// - areas and sum normals add up.
    pub fn check_well_formed(
        &self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        materials: Option<&[u32]>,
    ) -> Result<(), String> {
        let n = triangles.len();
        if self.face_order.len() != n || self.face_position.len() != n {
            return Err(format!(
                "face_order has {} entries for {n} faces",
                self.face_order.len()
            ));
        }
        let mut seen = vec![false; n];
        for (i, &f) in self.face_order.iter().enumerate() {
            if f as usize >= n || seen[f as usize] {
                return Err(format!("face_order[{i}] = {f} is out of range or repeated"));
            }
            seen[f as usize] = true;
            if self.face_position[f as usize] as usize != i {
                return Err(format!("face_position[{f}] does not point back to {i}"));
            }
        }
        let range_of = |r: NodeRef| -> std::ops::Range<u32> {
            match r {
                NodeRef::Face(f) => {
                    let p = self.face_position[f as usize];
                    p..p + 1
                }
                NodeRef::Cluster(i) => self.nodes[i as usize].faces.clone(),
            }
        };
        let mut parents = vec![0u32; self.nodes.len()];
        let mut face_parent = vec![0u32; n];
        for (i, node) in self.nodes.iter().enumerate() {
            for c in node.children() {
                match c {
                    NodeRef::Cluster(j) if j as usize >= i => {
                        return Err(format!("node {i} has child {j} built after it"))
                    }
                    NodeRef::Cluster(j) => parents[j as usize] += 1,
                    NodeRef::Face(f) if f as usize >= n => {
                        return Err(format!("node {i} has child face {f} out of range"))
                    }
                    NodeRef::Face(f) => face_parent[f as usize] += 1,
                }
            }
            let (l, r) = (range_of(node.children()[0]), range_of(node.children()[1]));
            if l.start != node.faces.start || l.end != r.start || r.end != node.faces.end {
                return Err(format!(
                    "node {i}: children ranges {l:?} + {r:?} do not tile {:?}",
                    node.faces
                ));
            }
        }
        let mut roots = vec![0u32; self.nodes.len()];
        let mut face_roots = vec![0u32; n];
        let mut covered = 0usize;
        for (s, surf) in self.surfaces.iter().enumerate() {
            match surf.root {
                NodeRef::Cluster(i) => roots[i as usize] += 1,
                NodeRef::Face(f) => face_roots[f as usize] += 1,
            }
            if range_of(surf.root) != surf.faces {
                return Err(format!("surface {s}: root range differs from the surface's faces"));
            }
            covered += surf.faces.len();
            if let Some(m) = materials {
                for &f in &self.face_order[surf.faces.start as usize..surf.faces.end as usize] {
                    if m[f as usize] != surf.material {
                        return Err(format!(
                            "surface {s} mixes materials {} and {}",
                            surf.material, m[f as usize]
                        ));
                    }
                }
            }
        }
        if covered != n {
            return Err(format!("surfaces cover {covered} of {n} faces"));
        }
        for i in 0..self.nodes.len() {
            if parents[i] + roots[i] != 1 {
                return Err(format!(
                    "node {i} has {} parents and is root of {} surfaces",
                    parents[i], roots[i]
                ));
            }
        }
        for f in 0..n {
            if face_parent[f] + face_roots[f] != 1 {
                return Err(format!(
                    "face {f} has {} parents and is root {} times",
                    face_parent[f], face_roots[f]
                ));
            }
        }

        // Connectivity of every cluster, with a stamp array over faces.
        let graph = dual_graph(positions, triangles, materials);
        let mut adj_start = vec![0usize; n + 1];
        for &(a, b, _) in &graph.edges {
            adj_start[a as usize + 1] += 1;
            adj_start[b as usize + 1] += 1;
        }
        for i in 0..n {
            adj_start[i + 1] += adj_start[i];
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![0u32; adj_start[n]];
        for &(a, b, _) in &graph.edges {
            adj[fill[a as usize]] = b;
            fill[a as usize] += 1;
            adj[fill[b as usize]] = a;
            fill[b as usize] += 1;
        }
        let mut stamp = vec![u32::MAX; n];
        let mut visited = vec![u32::MAX; n];
        let mut queue = Vec::new();
        for (i, node) in self.nodes.iter().enumerate() {
            let faces = &self.face_order[node.faces.start as usize..node.faces.end as usize];
            for &f in faces {
                stamp[f as usize] = i as u32;
            }
            queue.clear();
            queue.push(faces[0]);
            visited[faces[0] as usize] = i as u32;
            let mut reached = 0;
            while let Some(f) = queue.pop() {
                reached += 1;
                for &g in &adj[adj_start[f as usize]..adj_start[f as usize + 1]] {
                    if stamp[g as usize] == i as u32 && visited[g as usize] != i as u32 {
                        visited[g as usize] = i as u32;
                        queue.push(g);
                    }
                }
            }
            if reached != faces.len() {
                return Err(format!(
                    "node {i} is not connected: {reached} of {} faces reachable",
                    faces.len()
                ));
            }
            // Box containment, with a tolerance for f32 storage.
            let obb = &node.obb;
            let scale = obb
                .half_extents
                .max_element()
                .max(obb.center.abs().max_element())
                .max(f32::MIN_POSITIVE);
            let tol = scale * 1e-5;
            for &f in faces {
                for v in triangles[f as usize] {
                    let p = positions[v as usize];
                    if !obb.contains(p, tol) {
                        return Err(format!("node {i}: box does not contain vertex {v} of face {f}"));
                    }
                }
            }
            // Areas and sum normals add up.
            let child_area: f32 = node
                .children()
                .iter()
                .map(|&c| self.area_of(c, positions, triangles))
                .sum();
            if (child_area - node.area).abs() > 1e-3 * node.area.max(f32::MIN_POSITIVE) + 1e-30 {
                return Err(format!("node {i}: area {} but children sum to {child_area}", node.area));
            }
            if !(node.sum_normal.as_dvec3().length() <= node.area as f64 * (1.0 + 1e-4) + 1e-30) {
                return Err(format!(
                    "node {i}: |S| = {} exceeds area {}",
                    node.sum_normal.length(),
                    node.area
                ));
            }
        }
        Ok(())
    }

    fn area_of(&self, r: NodeRef, positions: &[Vec3], triangles: &[[u32; 3]]) -> f32 {
        match r {
            NodeRef::Cluster(i) => self.nodes[i as usize].area,
            NodeRef::Face(f) => {
                let [a, b, c] = triangles[f as usize].map(|v| positions[v as usize].as_dvec3());
                ((b - a).cross(c - a).length() * 0.5) as f32
            }
        }
    }
}
