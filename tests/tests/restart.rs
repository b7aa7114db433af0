//! Restartable stages: a rebake reads from the stage caches exactly what
//! its changes leave valid, recomputes the rest, and writes the same bytes
//! as a bake without any cache. A damaged cache entry is caught and
//! recomputed, never trusted.

mod common;

use std::path::{Path, PathBuf};

use bake::cache::Outcome;
use bake::pipeline::{bake_with, BakeOptions, Report, SceneSource};

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("restart-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A Cornell box scene file in `dir` with `extra` TOML after the model and
/// camera; `camera_x` moves the camera.
fn scene(dir: &Path, name: &str, camera_x: f32, extra: &str) -> SceneSource {
    let obj = common::root().join("fixtures/cornell-box/cornell_box.obj");
    let text = format!(
        "[[model]]\npath = {:?}\n\n[[camera]]\nname = \"front\"\nposition = [{camera_x}, 273, -800]\ntarget = [278, 273, -799]\nfov_y_deg = 39.3\n\n{extra}\n",
        obj.display().to_string()
    );
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    SceneSource::File(path)
}

fn bake(src: &SceneSource, out: &Path, cache: Option<&Path>) -> (Report, Vec<u8>) {
    let opts = BakeOptions {
        cache: cache.map(Path::to_path_buf),
        ..Default::default()
    };
    let (_, report) = bake_with(src, &opts, out, None).unwrap();
    (report, std::fs::read(out.join("baked.glb")).unwrap())
}

fn outcome(r: &Report, stage: &str) -> Outcome {
    r.cache
        .iter()
        .find(|e| e.stage == stage)
        .unwrap_or_else(|| panic!("no cache event for {stage}: {:?}", r.cache))
        .outcome
}

/// The bake of `src` without a cache, for the bit-identity checks.
fn clean(src: &SceneSource, tag: &str) -> Vec<u8> {
    bake(src, &dir(&format!("clean-{tag}")), None).1
}

#[test]
fn rebakes_reuse_what_their_changes_leave_valid_and_match_clean_bakes() {
    let d = dir("main");
    let cache = d.join("cache");
    let base = scene(&d, "base.toml", 278.0, "");
    let out = d.join("out");

    let (first, glb) = bake(&base, &out, Some(&cache));
    for s in ["cluster", "volumes", "solve", "lightmaps"] {
        assert_eq!(outcome(&first, s), Outcome::Computed, "{s} on an empty cache");
    }
    assert_eq!(
        glb,
        clean(&base, "base"),
        "a caching bake writes what a bake without one writes"
    );

    // Nothing changed: everything up to the output comes from the cache.
    let (again, glb2) = bake(&base, &out, Some(&cache));
    for s in ["cluster", "solve", "charts", "lightmaps"] {
        assert_eq!(outcome(&again, s), Outcome::Reused, "{s} unchanged");
    }
    assert_eq!(outcome(&again, "rays"), Outcome::Skipped);
    assert_eq!(glb2, glb, "a bake from the cache is bit-identical");

    // A camera: only the output is assembled again (with the new camera).
    let moved = scene(&d, "camera.toml", 200.0, "");
    let (r, g) = bake(&moved, &d.join("out-camera"), Some(&cache));
    for s in ["cluster", "solve", "lightmaps"] {
        assert_eq!(outcome(&r, s), Outcome::Reused, "camera change: {s}");
    }
    assert_eq!(g, clean(&moved, "camera"));
    assert_ne!(g, glb, "the camera is in the GLB");

    // A light: re-solved, not re-clustered; the volume hierarchy stays.
    let lit = scene(
        &d,
        "light.toml",
        278.0,
        "[[light]]\nkind = \"point\"\nposition = [278, 400, 278]\nintensity = [2000, 2000, 2000]\n",
    );
    let (r, g) = bake(&lit, &d.join("out-light"), Some(&cache));
    assert_eq!(outcome(&r, "cluster"), Outcome::Reused);
    assert_eq!(outcome(&r, "volumes"), Outcome::Reused);
    assert_eq!(outcome(&r, "solve"), Outcome::Computed);
    assert_eq!(g, clean(&lit, "light"));

    // A material (an object's reflectance): re-solved, not re-clustered.
    let darker = scene(
        &d,
        "material.toml",
        278.0,
        "[[object]]\nname = \"floor\"\nreflectance_scale = 0.5\n",
    );
    let (r, g) = bake(&darker, &d.join("out-material"), Some(&cache));
    assert_eq!(outcome(&r, "cluster"), Outcome::Reused);
    assert_eq!(outcome(&r, "solve"), Outcome::Computed);
    assert_eq!(g, clean(&darker, "material"));

    // Light-map density: the maps are baked again, the solution is kept.
    let dense = scene(&d, "density.toml", 278.0, "[settings]\nlightmap_density = 0.3\n");
    let (r, g) = bake(&dense, &d.join("out-density"), Some(&cache));
    assert_eq!(outcome(&r, "solve"), Outcome::Reused);
    assert_eq!(outcome(&r, "lightmaps"), Outcome::Computed);
    assert_eq!(g, clean(&dense, "density"));

    // And the texel budget (the shadow detail's spacing does not follow it).
    let budget = scene(
        &d,
        "budget.toml",
        278.0,
        "[settings]\nlightmap_budget_texels = 262144\n",
    );
    let (r, g) = bake(&budget, &d.join("out-budget"), Some(&cache));
    assert_eq!(outcome(&r, "solve"), Outcome::Reused);
    assert_eq!(outcome(&r, "lightmaps"), Outcome::Computed);
    assert_eq!(g, clean(&budget, "budget"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn damaged_cache_entries_are_recomputed_not_trusted() {
    let d = dir("damaged");
    let cache = d.join("cache");
    let base = scene(&d, "base.toml", 278.0, "");
    let (_, glb) = bake(&base, &d.join("out"), Some(&cache));
    let entries = |stage: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(cache.join(stage))
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        v.sort();
        v
    };
    // Truncate the solution, flip a byte of one mesh's clusters, and put
    // garbage in place of the light maps.
    let solve = entries("solve").remove(0);
    let bytes = std::fs::read(&solve).unwrap();
    std::fs::write(&solve, &bytes[..bytes.len() / 2]).unwrap();
    let cluster = entries("cluster").remove(0);
    let mut bytes = std::fs::read(&cluster).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&cluster, &bytes).unwrap();
    let maps = entries("lightmaps").remove(0);
    std::fs::write(&maps, b"not a cache file").unwrap();

    let (r, g) = bake(&base, &d.join("out"), Some(&cache));
    assert_eq!(outcome(&r, "solve"), Outcome::Recomputed);
    assert_eq!(outcome(&r, "cluster"), Outcome::Recomputed);
    assert_eq!(outcome(&r, "lightmaps"), Outcome::Recomputed);
    let problems: Vec<&String> = r.cache.iter().flat_map(|e| &e.problems).collect();
    assert!(problems.iter().any(|p| p.contains("truncated")), "{problems:?}");
    assert!(problems.iter().any(|p| p.contains("checksum")), "{problems:?}");
    assert!(problems.iter().any(|p| p.contains("magic")), "{problems:?}");
    assert_eq!(g, glb, "recomputed output equals the first bake's");
    // The entries were rewritten whole: the next bake reuses them all.
    let (r, g) = bake(&base, &d.join("out"), Some(&cache));
    for s in ["cluster", "solve", "lightmaps"] {
        assert_eq!(outcome(&r, s), Outcome::Reused, "{s} after the repair");
    }
    assert_eq!(g, glb);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_cache_path_that_is_a_file_bakes_without_a_cache() {
    let d = dir("file");
    let base = scene(&d, "base.toml", 278.0, "");
    let not_a_folder = d.join("cache");
    std::fs::write(&not_a_folder, b"someone's file").unwrap();
    let (report, glb) = bake(&base, &d.join("out"), Some(&not_a_folder));
    assert!(report.cache.is_empty(), "no cache was used: {:?}", report.cache);
    assert_eq!(glb, clean(&base, "file"), "the bake is whole");
    assert_eq!(
        std::fs::read(&not_a_folder).unwrap(),
        b"someone's file",
        "the file is untouched"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// The light maps' shadow detail (`lightmap_shadow_samples`) is computed
/// with the solve, reaches the light maps, and survives the solve cache:
/// a rebake from the cache writes the same bytes.
#[test]
fn shadow_detail_reaches_the_light_maps_and_the_cache() {
    let d = dir("shadow");
    let cache = d.join("cache");
    let settings = "[settings]\nlightmap_budget_texels = 65536\nlightmap_shadow_samples = 4\n";
    let with = scene(&d, "with.toml", 278.0, settings);
    let without = scene(
        &d,
        "without.toml",
        278.0,
        "[settings]\nlightmap_budget_texels = 65536\nlightmap_shadow_samples = 0\n",
    );
    let (first, bytes) = bake(&with, &d.join("a"), Some(&cache));
    let solve = first.solve.as_ref().unwrap();
    assert!(
        solve.shadow_detail_points > 0 && solve.shadow_detail_rays > 0,
        "{solve:?}"
    );
    let (again, bytes_again) = bake(&with, &d.join("b"), Some(&cache));
    assert_eq!(outcome(&again, "solve"), Outcome::Reused);
    assert!(bytes == bytes_again, "a rebake from the cache differs");
    let (off, bytes_off) = bake(&without, &d.join("c"), None);
    assert_eq!(off.solve.as_ref().unwrap().shadow_detail_points, 0);
    assert!(bytes != bytes_off, "the detail changed nothing");
}
