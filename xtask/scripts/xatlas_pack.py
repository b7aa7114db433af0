#!/usr/bin/env python3
"""xatlas on the same input as `cargo xtask bench atlas`, for a side-by-side
measure. Called by the bench; not part of the bake.

    xatlas_pack.py full|pack IN.bin OUT.bin TEXELS_PER_UNIT PADDING

`full`: IN.bin is an indexed 3D mesh; xatlas charts, parameterizes and packs
it (its own defaults but for the density and padding).
`pack`: IN.bin is an indexed 2D mesh, the bake's charts in world units, one
connected piece per chart; xatlas only packs it (`add_uv_mesh`).

IN.bin (little-endian): u32 dims (2 or 3), u32 vertices, u32 triangles,
f32 × dims × vertices, u32 × 3 × triangles; in `pack` mode then u32 ×
triangles, each triangle's chart (xatlas finds UV charts by equal UVs, so
charts are kept apart as materials).
OUT.bin: u32 width, u32 height, u32 atlases, u32 charts, f32 mean
utilization as xatlas reports it, f64 seconds (generate only), then per
triangle corner u32 atlas, f32 u, f32 v in texels.

Setup: python3 -m venv target/xatlas-venv &&
       target/xatlas-venv/bin/pip install xatlas==0.0.11 numpy
"""
import struct
import sys
import time

import numpy as np
import xatlas


def main():
    mode, src, dst, tpu, padding = sys.argv[1:6]
    raw = open(src, "rb").read()
    dims, nv, nt = struct.unpack_from("<III", raw, 0)
    off = 12
    verts = np.frombuffer(raw, dtype="<f4", count=dims * nv, offset=off).reshape(nv, dims)
    off += 4 * dims * nv
    idx = np.frombuffer(raw, dtype="<u4", count=3 * nt, offset=off).reshape(nt, 3)
    off += 12 * nt
    atlas = xatlas.Atlas()
    if mode == "full":
        atlas.add_mesh(np.ascontiguousarray(verts, dtype=np.float32), np.ascontiguousarray(idx, dtype=np.uint32))
    else:
        charts = np.frombuffer(raw, dtype="<u4", count=nt, offset=off)
        atlas.add_uv_mesh(
            np.ascontiguousarray(verts, dtype=np.float32),
            np.ascontiguousarray(idx, dtype=np.uint32),
            np.ascontiguousarray(charts, dtype=np.uint32).reshape(-1, 1),
        )
    pack = xatlas.PackOptions()
    pack.texels_per_unit = float(tpu)
    pack.padding = int(padding)
    t = time.perf_counter()
    atlas.generate(pack_options=pack)
    seconds = time.perf_counter() - t
    vmap, indices, uvs = atlas[0]
    atlas_of, _chart_of = atlas.get_mesh_vertex_assignment(0)
    w, h = atlas.width, atlas.height
    util = float(np.mean([atlas.get_utilization(i) for i in range(atlas.atlas_count)]))
    corners = indices.reshape(-1)
    out = bytearray(struct.pack("<IIIIfd", w, h, atlas.atlas_count, atlas.chart_count, util, seconds))
    rec = np.zeros(len(corners), dtype=[("a", "<u4"), ("u", "<f4"), ("v", "<f4")])
    rec["a"] = atlas_of[corners]
    rec["u"] = uvs[corners, 0] * w
    rec["v"] = uvs[corners, 1] * h
    out += rec.tobytes()
    open(dst, "wb").write(out)


if __name__ == "__main__":
    main()
