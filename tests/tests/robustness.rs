//! Truncates and mutates every valid scene file under `shared/scenes`
//! thousands of times and checks that loading never panics and always ends.
//!
//! Set `FUZZ_CASES` to change the number of mutations (default 3000).

mod common;

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use rayon::prelude::*;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// The valid model files (they load cleanly), with the side files they read.
fn corpus() -> Vec<(PathBuf, Vec<PathBuf>)> {
    let dir = common::scenes_dir();
    let mut out = Vec::new();
    for f in common::files_under(&dir) {
        if f.to_string_lossy().contains("invalid-inputs") || !common::is_model(&f) {
            continue;
        }
        if scene::load(&f).is_err() {
            continue;
        }
        let folder = f.parent().unwrap();
        let side: Vec<PathBuf> = common::files_under(folder)
            .into_iter()
            .filter(|p| {
                let e = p
                    .extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase())
                    .unwrap_or_default();
                p.parent() == Some(folder) && matches!(e.as_str(), "bin" | "mtl" | "png" | "jpg")
            })
            .collect();
        out.push((f, side));
    }
    out
}

fn mutate(bytes: &mut Vec<u8>, rng: &mut Rng) {
    match rng.below(5) {
        0 => {
            let n = rng.below(bytes.len() + 1);
            bytes.truncate(n);
        }
        1 => {
            for _ in 0..1 + rng.below(8) {
                if bytes.is_empty() {
                    break;
                }
                let i = rng.below(bytes.len());
                bytes[i] = rng.next() as u8;
            }
        }
        2 => {
            // Replace a run of digits with an extreme number: exercises counts,
            // offsets, indices and lengths rather than just breaking syntax.
            let digits: Vec<usize> = (0..bytes.len()).filter(|&i| bytes[i].is_ascii_digit()).collect();
            if digits.is_empty() {
                return;
            }
            let mut s = digits[rng.below(digits.len())];
            while s > 0 && bytes[s - 1].is_ascii_digit() {
                s -= 1;
            }
            let mut e = s;
            while e < bytes.len() && bytes[e].is_ascii_digit() {
                e += 1;
            }
            let repl = [
                "0",
                "1",
                "3",
                "255",
                "65535",
                "4294967295",
                "18446744073709551615",
                "99999999999",
                "-1",
                "1e39",
                "nan",
            ];
            let r = repl[rng.below(repl.len())].as_bytes().to_vec();
            bytes.splice(s..e, r);
        }
        3 => {
            // Duplicate a slice (repeated keys, repeated lines).
            if bytes.len() > 2 {
                let a = rng.below(bytes.len());
                let b = (a + 1 + rng.below(64)).min(bytes.len());
                let chunk = bytes[a..b].to_vec();
                let at = rng.below(bytes.len());
                bytes.splice(at..at, chunk);
            }
        }
        _ => {
            // Delete a slice.
            if bytes.len() > 2 {
                let a = rng.below(bytes.len());
                let b = (a + 1 + rng.below(64)).min(bytes.len());
                bytes.drain(a..b);
            }
        }
    }
}

fn load_with_timeout(path: PathBuf, limit: Duration) -> Result<Result<(), String>, String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let r = std::panic::catch_unwind(|| scene::load(&path).map(|_| ()));
        let _ = tx.send(r);
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(Ok(()))) => Ok(Ok(())),
        Ok(Ok(Err(e))) => {
            if matches!(e, scene::SceneError::ParserPanic { .. }) {
                Err(format!("a parser panicked: {e}"))
            } else {
                Ok(Err(e.to_string()))
            }
        }
        Ok(Err(_)) => Err("load panicked".into()),
        Err(_) => Err(format!("load did not finish within {limit:?}")),
    }
}

#[test]
fn mutated_scene_files_never_panic_or_hang() {
    let corpus = corpus();
    assert!(
        corpus.len() >= 10,
        "expected the shared scenes, found {} valid models",
        corpus.len()
    );
    let cases: usize = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    // Weight small files: big ones are slow to parse and mostly fail early.
    let weights: Vec<usize> = corpus
        .iter()
        .map(|(f, _)| {
            let len = std::fs::metadata(f).map(|m| m.len()).unwrap_or(0);
            if len > 1_000_000 {
                1
            } else if len > 100_000 {
                4
            } else {
                20
            }
        })
        .collect();
    let total_w: usize = weights.iter().sum();
    let tmp = std::env::temp_dir().join(format!("scene-fuzz-{}", std::process::id()));
    let failures: Vec<String> = (0..cases)
        .into_par_iter()
        .filter_map(|case| {
            let mut rng = Rng(case as u64 * 0x1234_5678_9ABC + 7);
            let mut pick = rng.below(total_w);
            let mut idx = 0;
            while pick >= weights[idx] {
                pick -= weights[idx];
                idx += 1;
            }
            let (model, side) = &corpus[idx];
            let dir = tmp.join(case.to_string());
            std::fs::create_dir_all(&dir).unwrap();
            for f in std::iter::once(model).chain(side) {
                std::fs::copy(f, dir.join(f.file_name().unwrap())).unwrap();
            }
            // Mutate the model itself most of the time, else a side file.
            let target: &Path = if side.is_empty() || rng.below(4) != 0 {
                model
            } else {
                &side[rng.below(side.len())]
            };
            let tpath = dir.join(target.file_name().unwrap());
            let mut bytes = std::fs::read(&tpath).unwrap();
            for _ in 0..1 + rng.below(3) {
                mutate(&mut bytes, &mut rng);
            }
            std::fs::write(&tpath, &bytes).unwrap();
            let r = load_with_timeout(dir.join(model.file_name().unwrap()), Duration::from_secs(60));
            let _ = std::fs::remove_dir_all(&dir);
            r.err()
                .map(|e| format!("case {case} ({} mutated): {e}", target.display()))
        })
        .collect();
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
