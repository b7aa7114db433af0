//! End to end: bake the bundled Cornell box in process and check
//! `baked.glb`: attributes, physical sanity, the Khronos glTF Validator,
//! determinism across thread counts, and agreement with the matrix
//! reference solver on the same triangles.

mod common;

use std::path::{Path, PathBuf};

use bake::pipeline::{bake, SceneSource, Stage};

fn cornell() -> SceneSource {
    SceneSource::File(common::root().join("fixtures/cornell-box/scene.toml"))
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bake-out-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read_radiosity(glb: &Path) -> Vec<[f32; 3]> {
    let (doc, buffers, _) = gltf::import(glb).unwrap();
    let mut out = Vec::new();
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            let (_, acc) = prim
                .attributes()
                .find(|(s, _)| matches!(s, gltf::Semantic::Extras(n) if n == "RADIOSITY"))
                .expect("_RADIOSITY attribute");
            let view = acc.view().unwrap();
            let data = &buffers[view.buffer().index()][view.offset()..view.offset() + view.length()];
            out.extend(
                data.chunks_exact(12)
                    .map(|c| [0, 4, 8].map(|k| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]))),
            );
            // Vertex-lit primitives carry COLOR_0; light-mapped ones TEXCOORD_1
            // and a material whose base colour is the light map.
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            if reader.read_tex_coords(1).is_some() {
                let t = prim.material().pbr_metallic_roughness().base_color_texture();
                assert_eq!(t.map(|t| t.tex_coord()), Some(1), "light map on TEXCOORD_1");
            } else {
                assert!(reader.read_colors(0).is_some(), "COLOR_0");
            }
        }
    }
    out
}

#[test]
fn cornell_bake_writes_a_plausible_baked_gltf() {
    let dir = out_dir("cornell");
    let (_, report) = bake(&cornell(), Stage::Output, None, &dir).unwrap();
    let glb = dir.join("baked.glb");
    let rad = read_radiosity(&glb);
    assert_eq!(rad.len(), report.output.as_ref().unwrap().vertices);
    assert!(rad.iter().all(|c| c.iter().all(|x| x.is_finite() && *x >= 0.0)));
    // The light's own exitance is π × (18.387, 10.9873, 2.75357); its vertices carry at least that.
    let emitted_r = std::f32::consts::PI * 18.387;
    let bright = rad.iter().filter(|c| c[0] >= emitted_r * 0.999).count();
    assert!(
        bright >= 4,
        "{bright} vertices at least as bright as the light's emission"
    );
    // Nearly everything is lit: the file's floor also holds the blocks'
    // footprints, which lie under the blocks and rightly stay dark.
    let lit = rad.iter().filter(|c| c[0] > 0.0).count();
    assert!(lit * 10 >= rad.len() * 8, "only {lit} of {} vertices lit", rad.len());
    // Previews: one while solving, one at the end.
    assert!(dir.join("preview/iter-001.png").exists(), "no progressive preview");
    let final_png = image::open(dir.join("preview/final.png")).unwrap().to_rgb8();
    let lit = final_png.pixels().filter(|p| p.0.iter().any(|&c| c > 40)).count();
    assert!(
        lit * 4 > final_png.pixels().len(),
        "the final preview is mostly dark: {lit} lit pixels"
    );
    let solve = report.solve.as_ref().unwrap();
    assert!(solve.iterations > 1 && solve.final_residual < 1e-3, "{solve:?}");
    assert!(!solve.convergence.is_empty());
}

#[test]
fn baked_gltf_passes_the_khronos_validator() {
    let dir = out_dir("validator");
    bake(&cornell(), Stage::Output, None, &dir).unwrap();
    validate(&dir.join("baked.glb"));
}

/// Runs the Khronos glTF Validator on `glb` and fails on any error (skips,
/// saying why, where it is not installed; never under CI).
fn validate(glb: &Path) {
    let node_path = std::env::var("GLTF_VALIDATOR_NODE_PATH")
        .map(PathBuf::from)
        .unwrap_or_else(|_| common::root().join("target/node/node_modules"));
    let have = node_path.join("gltf-validator").exists()
        && std::process::Command::new("node").arg("--version").output().is_ok();
    if !have {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install the validator: npm install --prefix target/node gltf-validator (see .ci/run)"
        );
        println!("skipped: gltf-validator not found under {} (run .ci/run once, or npm install --prefix target/node gltf-validator)", node_path.display());
        return;
    }
    let out = std::process::Command::new("node")
        .arg(common::root().join("tests/validate_gltf.js"))
        .arg(glb)
        .env("NODE_PATH", &node_path)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "validator found errors:\n{report}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(report.contains("\"numErrors\": 0"), "{report}");
}

#[test]
fn bakes_are_bit_identical_whatever_the_thread_count() {
    let run = |threads: usize| {
        let dir = out_dir(&format!("threads{threads}"));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| bake(&cornell(), Stage::Output, None, &dir)).unwrap();
        std::fs::read(dir.join("baked.glb")).unwrap()
    };
    let one = run(1);
    let two = run(2);
    assert!(one == two, "baked.glb differs between 1 and 2 threads");
}

#[test]
fn cornell_hierarchical_solution_matches_the_matrix_reference() {
    use hrsolver::matrix::{form_factors, solve_gauss_seidel, Patch};
    use hrsolver::sampling::Polygon;
    let dir = out_dir("reference");
    let (baked, _) = bake(&cornell(), Stage::Bvh, None, &dir).unwrap();
    let rays = baked.rays.as_ref().unwrap();
    let (sol, _) = bake::solve::solve(
        &baked.scene,
        &baked.clusters,
        rays,
        baked.volumes.as_ref().map(|v| &v.0),
        baked.lights.as_ref(),
        &bake::progress::Silent,
        None,
        None,
    )
    .unwrap();
    // Reference over the same triangles, with the same ray-cast visibility.
    let scene = &baked.scene;
    let mut patches = Vec::new();
    let mut index = std::collections::HashMap::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        let mesh = &scene.meshes[inst.mesh as usize];
        for (f, t) in mesh.triangles.iter().enumerate() {
            let mat = &scene.materials[mesh.material_ids[f] as usize];
            let poly = Polygon::new(
                t.iter()
                    .map(|&v| {
                        inst.world_from_object
                            .transform_point3(mesh.positions[v as usize])
                            .as_dvec3()
                    })
                    .collect(),
            )
            .unwrap();
            index.insert((i, f as u32), patches.len());
            patches.push(Patch {
                polygon: poly,
                reflectance: mat.diffuse.as_dvec3(),
                emission: mat.emission.as_dvec3() * std::f64::consts::PI,
            });
        }
    }
    let vis = bake::solve::RayVisibility(rays);
    let ff = form_factors(&patches, 256, &vis);
    let reference = solve_gauss_seidel(&patches, &ff, 1e-10, 10_000);
    let (mut num, mut den) = (0.0, 0.0);
    for (s, &(inst, _)) in sol.placed.iter().enumerate() {
        for &(f, sn, b) in &sol.faces[s] {
            let r = reference.radiosity[index[&(inst, f)]];
            if r.max_element() > 100.0 {
                continue; // the light itself: both equal its emission plus a little
            }
            num += sn.length() * (b - r).length_squared();
            den += sn.length() * r.length_squared();
        }
    }
    let rms = (num / den).sqrt();
    println!("area-weighted relative RMS against the matrix solution: {rms:.4}");
    assert!(rms < 0.05, "relative RMS {rms}");
}

#[test]
fn a_textured_bake_carries_its_base_texture_and_the_renderer_shows_it() {
    // A floor quad with a 2×2 checker (red and blue) as its map_Kd, under the
    // default sky.
    let dir = out_dir("textured");
    std::fs::create_dir_all(&dir).unwrap();
    let checker = image::RgbaImage::from_fn(2, 2, |x, y| {
        if (x + y) % 2 == 0 {
            image::Rgba([220, 40, 40, 255])
        } else {
            image::Rgba([40, 40, 220, 255])
        }
    });
    checker.save(dir.join("checker.png")).unwrap();
    std::fs::write(dir.join("floor.mtl"), "newmtl checker\nKd 1 1 1\nmap_Kd checker.png\n").unwrap();
    std::fs::write(
        dir.join("floor.obj"),
        "mtllib floor.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 1 0\nusemtl checker\nf 1/1/1 4/4/1 3/3/1\nf 1/1/1 3/3/1 2/2/1\n",
    )
    .unwrap();
    let out = dir.join("out");
    bake(&SceneSource::File(dir.join("floor.obj")), Stage::Output, None, &out).unwrap();
    let glb = out.join("baked.glb");
    let baked = lightbake::read_scene_glb(&std::fs::read(&glb).unwrap()).unwrap();
    assert_eq!(baked.textures.len(), 1);
    assert_eq!((baked.textures[0].width, baked.textures[0].height), (2, 2));
    let m = &baked.materials[baked.meshes[0].primitives[0].material as usize];
    assert_eq!(m.base_texture, Some(0));
    assert!(m.base_mean.iter().all(|&c| c > 0.0 && c < 1.0), "{:?}", m.base_mean);
    validate(&glb);
    // Rendered from above, the quad shows both checker colours.
    let Some(r) = render_gl11::expect_renderer(bake::render::renderer()) else {
        return;
    };
    let gpu = r.upload(&baked).unwrap();
    let view = render_gl11::View {
        camera: lightbake::BakedCamera {
            name: "top".into(),
            position: [0.0, 3.0, 0.0],
            target: [0.0, 0.0, 0.0],
            up: [0.0, 0.0, -1.0],
            fov_y: 0.7,
            znear: None,
            zfar: None,
        },
        width: 64,
        height: 64,
        specular: render_gl11::SpecularMode::Off,
        output: render_gl11::Output::Display,
        lighting: render_gl11::Lighting::Baked,
        wireframe: false,
        exposure: None,
    };
    let f = r.render(&gpu, &view).unwrap();
    let px = |x: usize, y: usize| {
        let i = (y * 64 + x) * 4;
        [f.rgba8[i], f.rgba8[i + 1], f.rgba8[i + 2]]
    };
    let (a, b) = (px(24, 24), px(40, 24));
    assert!(a[0] > a[2] + 40 && b[2] > b[0] + 40, "checker not shown: {a:?} {b:?}");
}

#[test]
fn the_trade_sweep_measures_error_falling_with_epsilon() {
    let dir = out_dir("trade");
    let scene = common::root().join("fixtures/cornell-box/scene.toml");
    let opts = xtask::trade::TradeOptions {
        reference_epsilon: 1e-5,
        reference_final_gather: 0,
        final_gather: true,
        mc_paths: 256,
        mc_points: 500,
        light_maps: true,
    };
    let t = xtask::trade::run(scene.to_str().unwrap(), &opts, &dir).unwrap();
    let series: Vec<f64> = t
        .points
        .iter()
        .filter(|p| p.samples == 16 && p.final_gather == 0)
        .map(|p| p.relative_rms)
        .collect();
    assert_eq!(series.len(), 6);
    // Against the reference at ε = 1e-5: 1e-2 is far off, 3e-5 close. (The
    // bakes' meshes differ where patches refine the shadows, so they are
    // compared at the input vertices they share, whose values average the
    // corner fields of the small triangles around them: 4.2% at 3e-5; 2.9%
    // with the triangles' means, 0.2% before patches.)
    // Measured: 18.4% at 1e-2 (over 20% before the error bound took the
    // source's brightest part instead of its mean), 4.2% at 3e-5.
    assert!(series[0] > 0.15 && series[5] < 0.05, "{series:?}");
    for w in series.windows(2) {
        assert!(w[1] <= w[0] * 1.05 + 1e-4, "error grew as ε fell: {series:?}");
    }
    // The Monte Carlo reference: quiet enough to measure against, and every
    // point measured against it.
    let mc = t.monte_carlo.as_ref().expect("the Monte Carlo reference ran");
    assert!(mc.points > 400 && mc.noise < 0.05, "{mc:?}");
    assert!(t
        .points
        .iter()
        .all(|p| p.mc_relative_rms.is_some_and(|e| e.is_finite())));
    // The solver's estimate falls with the measured error.
    assert!(t.estimate.rank_correlation_fine > 0.5, "{:?}", t.estimate);
    assert!(t
        .points
        .iter()
        .all(|p| p.error_estimate.is_finite() && p.error_estimate > 0.0));
    // Light maps: more texels hold the solution more closely.
    let maps: Vec<f64> = t.light_maps.iter().map(|m| m.relative_rms).collect();
    assert_eq!(maps.len(), 5);
    assert!(maps[4] < maps[0], "{maps:?}");
    for f in [
        "trade.json",
        "error-vs-time.svg",
        "memory-vs-time.svg",
        "estimate-vs-error.svg",
        "lightmap-error-vs-texels.svg",
    ] {
        assert!(dir.join(f).metadata().unwrap().len() > 500, "{f}");
    }
}
