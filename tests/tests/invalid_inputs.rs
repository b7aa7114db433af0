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
