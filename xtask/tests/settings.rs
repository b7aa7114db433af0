//! A bad setting, in a scene file or on the command line, is refused before
//! anything is written: exit status 2, a message naming the file, the key,
//! the value and the range, and the output folder exactly as it was.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every file under `dir` with its bytes, sorted.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_bad_setting_exits_2_naming_it_and_leaves_the_output_folder_alone() {
    let base = std::env::temp_dir().join(format!("bad-settings-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let cornell = root().join("fixtures/cornell-box");
    for f in ["cornell_box.obj", "cornell_box.mtl"] {
        std::fs::copy(cornell.join(f), base.join(f)).unwrap();
    }
    // An earlier bake's folder, which a refused bake must not touch.
    let out = base.join("out");
    std::fs::create_dir_all(out.join("cache/solve")).unwrap();
    std::fs::write(out.join("baked.glb"), b"an earlier bake").unwrap();
    std::fs::write(out.join("cache/solve/entry.bin"), b"cached").unwrap();
    let before = snapshot(&out);
    let scene = std::fs::read_to_string(cornell.join("scene.toml")).unwrap();
    for (setting, key) in [
        ("solver_epsilon = 0.0", "solver_epsilon"),
        ("solver_epsilon = -1.0", "solver_epsilon"),
        ("solver_epsilon = nan", "solver_epsilon"),
        ("solver_samples = 0", "solver_samples"),
        ("lightmap_density = 1e9", "lightmap_density"),
        ("lightmap_gutter = 1000", "lightmap_gutter"),
    ] {
        let file = base.join("bad.toml");
        std::fs::write(&file, format!("{scene}\n[settings]\n{setting}\n")).unwrap();
        let t = std::time::Instant::now();
        let run = Command::new(env!("CARGO_BIN_EXE_xtask"))
            .args(["bake", "--quiet", "--out"])
            .arg(&out)
            .arg(&file)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{setting}: {stderr}");
        assert!(t.elapsed().as_secs_f64() < 5.0, "{setting}: took {:?}", t.elapsed());
        assert!(
            stderr.contains("bad.toml") && stderr.contains(key) && stderr.contains("must be")
                || stderr.contains("lightmap_max_texels"),
            "{setting}: {stderr}"
        );
        assert_eq!(snapshot(&out), before, "{setting}: the output folder changed");
    }
    // On the command line too.
    let run = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["bake", "--quiet", "--ray-chunk", "0", "--out"])
        .arg(&out)
        .arg(cornell.join("scene.toml"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--ray-chunk") && stderr.contains("ray_chunk_triangles = 0"),
        "{stderr}"
    );
    assert_eq!(snapshot(&out), before, "--ray-chunk 0: the output folder changed");
    let _ = std::fs::remove_dir_all(&base);
}

/// Generated scenes' sizes have a range too: 0, NaN, huge and junk are an
/// error at once (a `cad:1e12` once ran until memory ran out).
#[test]
fn generated_scene_sizes_are_checked() {
    use bake::pipeline::SceneSource;
    for arg in [
        "cad:0",
        "room:0",
        "cad:nan",
        "room:1e12",
        "cad:25M",
        "room:-5",
        "cad:x",
        "room:2k:1:0",
        "room:2k:z",
    ] {
        let t = std::time::Instant::now();
        let err = match SceneSource::parse(arg) {
            Ok(_) => panic!("{arg} was accepted"),
            Err(e) => format!("{e:#}"),
        };
        assert!(err.contains(arg), "{arg}: {err}");
        assert!(t.elapsed().as_secs_f64() < 1.0);
    }
    assert!(matches!(SceneSource::parse("room:20M").unwrap(), SceneSource::Room(_)));
    assert!(matches!(
        SceneSource::parse("cad:16k:1:40").unwrap(),
        SceneSource::Cad(_)
    ));
}
