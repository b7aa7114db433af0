//! A stop request (what Ctrl-C sends) ends the solve after the current
//! iteration, and the bake still writes a complete, valid output from the
//! best solution so far. Its own test binary: the stop flag is process-wide.

mod common;

use bake::pipeline::{bake, SceneSource, Stage};

#[test]
fn a_stop_request_writes_the_solution_so_far() {
    let dir = std::env::temp_dir().join(format!("interrupt-{}", std::process::id()));
    let scene = SceneSource::File(common::root().join("fixtures/cornell-box/scene.toml"));
    bake::request_stop();
    let (_, report) = bake(&scene, Stage::Output, None, &dir).unwrap();
    bake::clear_stop();
    let solve = report.solve.as_ref().unwrap();
    assert!(solve.interrupted);
    assert_eq!(solve.iterations, 1, "it stops after the first iteration");
    let glb = std::fs::read(dir.join("baked.glb")).unwrap();
    let baked = lightbake::read_scene_glb(&glb).unwrap();
    assert!(baked
        .meshes
        .iter()
        .all(|m| m.radiosity.iter().flatten().all(|x| x.is_finite())));
    // Uninterrupted, the same scene runs to convergence.
    let (_, full) = bake(&scene, Stage::Output, None, &dir.join("full")).unwrap();
    let full = full.solve.unwrap();
    assert!(!full.interrupted && full.iterations > 1);
    let _ = std::fs::remove_dir_all(&dir);
}
