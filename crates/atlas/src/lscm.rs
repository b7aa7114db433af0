//! Least-squares conformal maps (Lévy, Petitjean, Ray, Maillot 2002) on one
//! chart: the conformal energy of every triangle, two vertices pinned, the
//! normal equations factored by faer's sparse Cholesky.

use faer::prelude::Solve;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};
use glam::{DVec2, DVec3};

/// A chart's triangles over its own welded vertices.
pub(crate) struct ChartMesh {
    /// Local vertex positions.
    pub positions: Vec<DVec3>,
    /// Local triangles.
    pub triangles: Vec<[u32; 3]>,
}

/// Why a chart has no parameterization of its own (its children are tried).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Reject {
    /// Not a topological disc: closed, handles, several components, or
    /// non-manifold edges.
    Topology,
    /// The factorization failed (singular system).
    Solve,
}

/// Euler characteristic and boundary checks: a chart must be one connected
/// manifold piece of genus 0 with at least one boundary loop.
pub(crate) fn is_disc(mesh: &ChartMesh) -> bool {
    let n = mesh.positions.len();
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(mesh.triangles.len() * 3);
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b)));
        }
    }
    edges.sort_unstable();
    let mut unique = 0usize;
    let mut boundary: Vec<(u32, u32)> = Vec::new();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        match j - i {
            1 => boundary.push(edges[i]),
            2 => {}
            _ => return false,
        }
        unique += 1;
        i = j;
    }
    if boundary.is_empty() {
        return false;
    }
    // Connected components of the mesh and of the boundary, by union-find.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for t in &mesh.triangles {
        for k in 1..3 {
            let (a, b) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
            parent[a as usize] = b;
        }
    }
    let root = find(&mut parent, 0);
    if (0..n as u32).any(|v| find(&mut parent, v) != root) {
        return false;
    }
    let mut bparent: Vec<u32> = (0..n as u32).collect();
    let mut on_boundary = vec![false; n];
    for &(a, b) in &boundary {
        on_boundary[a as usize] = true;
        on_boundary[b as usize] = true;
        let (ra, rb) = (find(&mut bparent, a), find(&mut bparent, b));
        bparent[ra as usize] = rb;
    }
    let loops = (0..n as u32)
        .filter(|&v| on_boundary[v as usize] && find(&mut bparent, v) == v)
        .count() as i64;
    let chi = n as i64 - unique as i64 + mesh.triangles.len() as i64;
    // χ = 2 − 2g − b for a connected orientable surface with b boundaries.
    chi + loops == 2
}

/// Each triangle in its own orthonormal frame: q0 = 0, q1 on +x.
pub(crate) fn local_frame(p: [DVec3; 3]) -> [DVec2; 3] {
    let e1 = p[1] - p[0];
    let l1 = e1.length();
    let x = e1 / l1.max(f64::MIN_POSITIVE);
    let d2 = p[2] - p[0];
    let along = d2.dot(x);
    let across = (d2 - x * along).length();
    [DVec2::ZERO, DVec2::new(l1, 0.0), DVec2::new(along, across)]
}

/// Solves LSCM on a disc-like chart. Returns one UV per local vertex, in
/// the chart's world units up to a uniform scale (normalized by the caller).
pub(crate) fn solve(mesh: &ChartMesh) -> Result<Vec<DVec2>, Reject> {
    let n = mesh.positions.len();
    if !is_disc(mesh) {
        return Err(Reject::Topology);
    }
    if mesh.triangles.len() == 1 {
        let t = mesh.triangles[0];
        let q = local_frame(t.map(|v| mesh.positions[v as usize]));
        let mut uv = vec![DVec2::ZERO; n];
        for k in 0..3 {
            uv[t[k] as usize] = q[k];
        }
        return Ok(uv);
    }
    // Pins: two distant vertices (farthest from vertex 0, then farthest
    // from that one).
    let far = |from: DVec3| {
        (0..n)
            .max_by(|&a, &b| {
                (mesh.positions[a] - from)
                    .length_squared()
                    .total_cmp(&(mesh.positions[b] - from).length_squared())
            })
            .unwrap_or(0)
    };
    let pa = far(mesh.positions[0]);
    let pb = far(mesh.positions[pa]);
    if pa == pb {
        return Err(Reject::Solve);
    }
    let pinned = [
        (pa, DVec2::ZERO),
        (pb, DVec2::new((mesh.positions[pb] - mesh.positions[pa]).length(), 0.0)),
    ];
    // Free variable index of each (vertex, coordinate); pinned: None.
    let mut free = vec![u32::MAX; 2 * n];
    let mut next = 0u32;
    for v in 0..n {
        if v == pa || v == pb {
            continue;
        }
        free[2 * v] = next;
        free[2 * v + 1] = next + 1;
        next += 2;
    }
    let nfree = next as usize;
    let pinned_value = |var: usize| -> f64 {
        let v = var / 2;
        let p = if v == pa { pinned[0].1 } else { pinned[1].1 };
        if var.is_multiple_of(2) {
            p.x
        } else {
            p.y
        }
    };
    // Vertex adjacency (including self), CSR, for the 2×2 block pattern.
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(mesh.triangles.len() * 9);
    for t in &mesh.triangles {
        for &a in t {
            for &b in t {
                pairs.push((a, b));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut start = vec![0usize; n + 1];
    for &(a, _) in &pairs {
        start[a as usize + 1] += 1;
    }
    for v in 0..n {
        start[v + 1] += start[v];
    }
    let neighbour: Vec<u32> = pairs.iter().map(|p| p.1).collect();
    drop(pairs);
    // 2×2 blocks of AᵀA per adjacency slot, and the right-hand side.
    let mut blocks = vec![[0.0f64; 4]; neighbour.len()];
    let mut rhs = vec![0.0f64; nfree];
    for t in &mesh.triangles {
        let q = local_frame(t.map(|v| mesh.positions[v as usize]));
        let area2 = (q[1] - q[0]).perp_dot(q[2] - q[0]);
        if !(area2 > 0.0) {
            continue; // degenerate: no conformal energy to add
        }
        let s = 1.0 / (2.0 * area2).sqrt();
        // Coefficients of (u_j, v_j) in the two residual rows.
        let mut cx = [[0.0f64; 2]; 3];
        let mut cy = [[0.0f64; 2]; 3];
        for j in 0..3 {
            let e = q[(j + 2) % 3] - q[(j + 1) % 3];
            cx[j] = [e.x * s, -e.y * s];
            cy[j] = [e.y * s, e.x * s];
        }
        for (ja, &a) in t.iter().enumerate() {
            let row0 = start[a as usize];
            let row = &neighbour[row0..start[a as usize + 1]];
            for (jb, &b) in t.iter().enumerate() {
                let slot = row0 + row.binary_search(&b).expect("adjacency holds every triangle pair");
                for ca in 0..2 {
                    for cb in 0..2 {
                        let val = cx[ja][ca] * cx[jb][cb] + cy[ja][ca] * cy[jb][cb];
                        blocks[slot][ca * 2 + cb] += val;
                    }
                }
            }
        }
    }
    for a in 0..n {
        for slot in start[a]..start[a + 1] {
            let b = neighbour[slot] as usize;
            for ca in 0..2 {
                let fa = free[2 * a + ca];
                if fa == u32::MAX {
                    continue;
                }
                for cb in 0..2 {
                    if free[2 * b + cb] == u32::MAX {
                        rhs[fa as usize] -= blocks[slot][ca * 2 + cb] * pinned_value(2 * b + cb);
                    }
                }
            }
        }
    }
    // Lower triangle of the free block, column by column (free variables
    // are numbered in vertex order, so each column's rows come sorted).
    let mut col_ptr: Vec<usize> = Vec::with_capacity(nfree + 1);
    let mut row_idx: Vec<usize> = Vec::new();
    let mut values: Vec<f64> = Vec::new();
    col_ptr.push(0);
    for b in 0..n {
        for cb in 0..2 {
            let fb = free[2 * b + cb];
            if fb == u32::MAX {
                continue;
            }
            for slot in start[b]..start[b + 1] {
                let a = neighbour[slot] as usize;
                for ca in 0..2 {
                    let fa = free[2 * a + ca];
                    if fa == u32::MAX || fa < fb {
                        continue;
                    }
                    // M is symmetric: entry (a, b) equals block (b, a) transposed.
                    row_idx.push(fa as usize);
                    values.push(blocks[slot][cb * 2 + ca]);
                }
            }
            col_ptr.push(row_idx.len());
        }
    }
    drop(blocks);
    let symbolic = SymbolicSparseColMat::new_checked(nfree, nfree, col_ptr, None, row_idx);
    let matrix = SparseColMat::new(symbolic, values);
    let llt = matrix.sp_cholesky(Side::Lower).map_err(|_| Reject::Solve)?;
    let b = Mat::from_fn(nfree, 1, |i, _| rhs[i]);
    let x = llt.solve(&b);
    let mut uv = vec![DVec2::ZERO; n];
    for (v, out) in uv.iter_mut().enumerate() {
        let (fu, fv) = (free[2 * v], free[2 * v + 1]);
        *out = if fu == u32::MAX {
            if v == pa {
                pinned[0].1
            } else {
                pinned[1].1
            }
        } else {
            DVec2::new(x[(fu as usize, 0)], x[(fv as usize, 0)])
        };
        if !out.is_finite() {
            return Err(Reject::Solve);
        }
    }
    Ok(uv)
}
