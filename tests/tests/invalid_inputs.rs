//! Every file under `shared/scenes/invalid-inputs` gives a clear error or
//! loads (with warnings where the format allows): never a panic.

mod common;

#[test]
fn every_invalid_input_errors_clearly_or_loads() {
    let dir = common::scenes_dir().join("invalid-inputs");
    let files: Vec<_> = common::files_under(&dir)
        .into_iter()
        .filter(|p| common::is_model(p))
        .collect();
    assert!(
        files.len() > 100,
        "expected the invalid-inputs corpus, found {} files",
        files.len()
    );
    let (mut ok, mut err) = (0, 0);
    for f in &files {
        match scene::load(f) {
            Ok(_) => ok += 1,
            Err(e) => {
                err += 1;
                let msg = e.to_string();
                // A clear error names the file.
                assert!(
                    msg.contains(&f.file_name().unwrap().to_string_lossy().to_string()),
                    "{msg}"
                );
                assert!(
                    !matches!(e, scene::SceneError::ParserPanic { .. }),
                    "parser panicked on {}: {msg}",
                    f.display()
                );
                if std::env::var_os("SHOW_ERRORS").is_some() {
                    println!("{msg}");
                }
            }
        }
    }
    println!("{ok} loaded, {err} rejected");
}

#[test]
fn a_bad_camera_is_an_error_naming_it() {
    let dir = std::env::temp_dir().join(format!("bad-camera-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("t.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    for (line, says) in [
        ("position = [0, 0, nan]\ntarget = [0, 0, 0]", "must be finite"),
        ("position = [0, 0, 5]\ntarget = [0, 0, 5]", "looks nowhere"),
        (
            "position = [0, 0, 5]\ntarget = [0, 0, 0]\nfov_y_deg = 200.0",
            "fov_y_deg = 200",
        ),
        ("position = [0, 0, 5]\ntarget = [0, 0, 0]\nznear = -1.0", "znear = -1"),
        (
            "position = [0, 0, 5]\ntarget = [0, 0, 0]\nznear = 2.0\nzfar = 1.0",
            "zfar = 1",
        ),
    ] {
        let file = dir.join("s.toml");
        std::fs::write(
            &file,
            format!("[[model]]\npath = \"t.obj\"\n[[camera]]\nname = \"front\"\n{line}\n"),
        )
        .unwrap();
        let err = scene::load(&file).unwrap_err().to_string();
        assert!(
            err.contains("camera 'front'") && err.contains(says) && err.contains("s.toml"),
            "{line}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
