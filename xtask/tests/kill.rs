//! `kill -9` at any point of a bake: what is on disk is either absent or
//! whole (outputs are written to a temporary file and renamed), and the
//! next run completes with output bit-identical to a clean bake's.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn bake(out: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .arg("bake")
        .arg(root().join("fixtures/cornell-box/scene.toml"))
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the xtask binary runs")
}

#[test]
fn a_bake_killed_at_any_point_is_redone_bit_identically() {
    let base = std::env::temp_dir().join(format!("kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let clean_dir = base.join("clean");
    let t0 = Instant::now();
    assert!(bake(&clean_dir).wait().unwrap().success());
    let clean_time = t0.elapsed();
    let clean = std::fs::read(clean_dir.join("baked.glb")).unwrap();
    // Killed at every point of the bake, each time into a folder (and
    // stage cache) of its own: whatever the killed run left in the cache
    // carries over, and the next run completes with the clean output.
    for frac in [0.05, 0.2, 0.4, 0.6, 0.8, 0.95] {
        let dir = base.join(format!("killed-{frac}"));
        let mut child = bake(&dir);
        std::thread::sleep(clean_time.mul_f64(frac));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        // Whatever is there is whole.
        if let Ok(glb) = std::fs::read(dir.join("baked.glb")) {
            assert!(
                lightbake::read_scene_glb(&glb).is_ok(),
                "a killed bake left a partial baked.glb"
            );
        }
        if let Ok(r) = std::fs::read_to_string(dir.join("report.json")) {
            assert!(
                serde_json::from_str::<serde_json::Value>(&r).is_ok(),
                "partial report.json"
            );
        }
        let t1 = Instant::now();
        assert!(
            bake(&dir).wait().unwrap().success(),
            "the run after a kill at {frac} fails"
        );
        assert!(t1.elapsed() < clean_time * 20 + Duration::from_secs(30));
        assert_eq!(
            std::fs::read(dir.join("baked.glb")).unwrap(),
            clean,
            "the rebake after a kill at {frac} of the bake differs from a clean bake"
        );
        // No temporary file of the killed run is left, in the outputs or the cache.
        let mut folders = vec![dir.clone(), dir.join("preview")];
        for e in std::fs::read_dir(dir.join("cache")).unwrap().flatten() {
            folders.push(e.path());
        }
        for sub in folders {
            for e in std::fs::read_dir(&sub).unwrap().flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                assert!(!name.ends_with(".tmp"), "left behind: {}", e.path().display());
            }
        }
        // A third run reads the whole bake from the cache and writes the same bytes.
        assert!(bake(&dir).wait().unwrap().success());
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
        let solve = report["cache"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["stage"] == "solve")
            .unwrap();
        assert_eq!(solve["outcome"], "reused");
        assert_eq!(std::fs::read(dir.join("baked.glb")).unwrap(), clean);
    }
    let _ = std::fs::remove_dir_all(&base);
}
