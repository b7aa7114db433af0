//! House rules as plain tests: the dependency allow-lists of
//! `docs/architecture.md`, module docs, and no ignored tests.

mod common;

use std::collections::BTreeSet;

/// Per crate section of docs/architecture.md, the comma-separated list on
/// its line starting with `prefix`.
fn lists_from_doc(prefix: &str) -> Vec<(String, Vec<String>)> {
    let doc = std::fs::read_to_string(common::root().join("docs/architecture.md")).unwrap();
    let mut out = Vec::new();
    let mut current: Option<String> = None;
    for line in doc.lines() {
        if let Some(rest) = line.strip_prefix("## `") {
            current = rest.split('`').next().map(str::to_string);
        }
        if let Some(list) = line.strip_prefix(prefix) {
            let name = current
                .clone()
                .unwrap_or_else(|| panic!("a '{prefix}' line outside a crate section"));
            let items = list
                .split(',')
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect();
            out.push((name, items));
        }
    }
    out
}

fn allowed_from_doc() -> Vec<(String, BTreeSet<String>)> {
    lists_from_doc("Allowed dependencies:")
        .into_iter()
        .map(|(n, l)| (n, l.into_iter().collect()))
        .collect()
}

fn manifest_of(name: &str) -> std::path::PathBuf {
    let root = common::root();
    match name {
        "xtask" => root.join("xtask/Cargo.toml"),
        "bake-tests" => root.join("tests/Cargo.toml"),
        other => root.join("crates").join(other).join("Cargo.toml"),
    }
}

#[test]
fn every_crate_has_an_architecture_entry_and_keeps_to_its_allowed_dependencies() {
    let entries = allowed_from_doc();
    let ws: toml::Value = toml::from_str(&std::fs::read_to_string(common::root().join("Cargo.toml")).unwrap()).unwrap();
    let members: Vec<String> = ws["workspace"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    for m in &members {
        let manifest: toml::Value =
            toml::from_str(&std::fs::read_to_string(common::root().join(m).join("Cargo.toml")).unwrap()).unwrap();
        let name = manifest["package"]["name"].as_str().unwrap();
        let allowed = entries.iter().find(|(n, _)| n == name).unwrap_or_else(|| {
            panic!("crate {name} has no '## `{name}`' entry with an Allowed dependencies line in docs/architecture.md")
        });
        let deps: BTreeSet<String> = manifest
            .get("dependencies")
            .and_then(|d| d.as_table())
            .map(|t| t.keys().cloned().collect())
            .unwrap_or_default();
        let extra: Vec<&String> = deps.difference(&allowed.1).collect();
        assert!(
            extra.is_empty(),
            "{name} depends on {extra:?}, which docs/architecture.md does not allow"
        );
    }
}

#[test]
fn stage_crates_never_depend_on_later_stages() {
    // The direction of data flow, checked on the manifests themselves.
    let order = ["scene", "facecluster", "volbvh"];
    for name in &order {
        let text = std::fs::read_to_string(manifest_of(name)).unwrap();
        let manifest: toml::Value = toml::from_str(&text).unwrap();
        for section in ["dependencies", "dev-dependencies"] {
            let Some(t) = manifest.get(section).and_then(|d| d.as_table()) else {
                continue;
            };
            // Stage crates stay independent: none reads another's crate,
            // earlier or later, so each is usable alone.
            for other in &order {
                if other != name {
                    assert!(!t.contains_key(*other), "{name} must not depend on {other} ({section})");
                }
            }
        }
    }
}

#[test]
fn every_rust_file_opens_with_a_module_doc_and_no_test_is_ignored() {
    let mut bad = Vec::new();
    for dir in ["crates", "xtask", "tests"] {
        for f in common::files_under(&common::root().join(dir)) {
            if f.extension().is_none_or(|e| e != "rs") || f.components().any(|c| c.as_os_str() == "target") {
                continue;
            }
            let text = std::fs::read_to_string(&f).unwrap();
            if !text.trim_start().starts_with("//!") {
                bad.push(format!("{}: does not start with a //! module doc", f.display()));
            }
            let ignore_attr = ["#[", "ignore]"].concat();
            if text.contains(&ignore_attr) {
                bad.push(format!(
                    "{}: has an ignored test; gate slow tests on an environment variable instead",
                    f.display()
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// Every package `name` reaches through `Cargo.lock`, itself included.
fn lock_closure(name: &str) -> BTreeSet<String> {
    let lock: toml::Value =
        toml::from_str(&std::fs::read_to_string(common::root().join("Cargo.lock")).unwrap()).unwrap();
    let packages = lock["package"].as_array().unwrap();
    let deps_of = |n: &str| -> Vec<String> {
        packages
            .iter()
            .filter(|p| p["name"].as_str() == Some(n))
            .flat_map(|p| {
                p.get("dependencies")
                    .and_then(|d| d.as_array())
                    .cloned()
                    .unwrap_or_default()
            })
            .map(|d| d.as_str().unwrap().split(' ').next().unwrap().to_string())
            .collect()
    };
    let mut seen = BTreeSet::new();
    let mut stack = vec![name.to_string()];
    while let Some(n) = stack.pop() {
        if seen.insert(n.clone()) {
            stack.extend(deps_of(&n));
        }
    }
    seen
}

#[test]
fn the_bake_builds_without_a_window_system() {
    // `cargo xtask bake` builds xtask: the viewer's window system (winit,
    // X11, Wayland) is the `viewer` crate's alone.
    let reach = lock_closure("xtask");
    for windowing in ["winit", "x11rb", "wayland-client", "viewer"] {
        assert!(
            !reach.contains(windowing),
            "xtask reaches {windowing} through Cargo.lock"
        );
    }
    assert!(
        lock_closure("viewer").contains("winit"),
        "the closure walk finds nothing"
    );
}

/// Per crate, the `Must not reach:` list of docs/architecture.md.
fn forbidden_from_doc() -> Vec<(String, Vec<String>)> {
    lists_from_doc("Must not reach:")
}

/// Every package in `name`'s normal dependency tree, as a build of that
/// crate alone resolves it (its default features only), itself included.
fn tree_of(name: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .current_dir(common::root())
        .args([
            "tree",
            "--offline",
            "-p",
            name,
            "-e",
            "normal",
            "--prefix",
            "none",
            "-f",
            "{p}",
        ])
        .output()
        .expect("running cargo tree");
    assert!(
        out.status.success(),
        "cargo tree -p {name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn no_crate_reaches_what_it_must_not_through_any_path() {
    let rules = forbidden_from_doc();
    for must in ["render-gl11", "lightbake", "bake", "hrsolver", "scene"] {
        assert!(
            rules.iter().any(|(n, _)| n == must),
            "docs/architecture.md has no Must not reach line for {must}"
        );
    }
    let mut bad = Vec::new();
    for (name, forbidden) in &rules {
        let tree = tree_of(name);
        assert!(tree.contains(name.as_str()), "cargo tree -p {name} lists nothing");
        for f in forbidden {
            if tree.contains(f.as_str()) {
                bad.push(format!("{name} reaches {f}"));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // The walk sees through crates: render-gl11 reaches texels only by way
    // of lightbake, and the bake reaches faer only by way of atlas.
    assert!(tree_of("render-gl11").contains("texels"));
    assert!(tree_of("bake").contains("faer"));
}

#[test]
fn xtask_holds_the_command_line_benches_and_studies_only() {
    let doc = std::fs::read_to_string(common::root().join("docs/architecture.md")).unwrap();
    let files = doc
        .split("## `xtask`")
        .nth(1)
        .and_then(|s| s.lines().find_map(|l| l.strip_prefix("Files:")))
        .expect("docs/architecture.md lists xtask's Files:");
    let listed: Vec<(String, String)> = files
        .split(',')
        .map(|f| {
            let (file, role) = f.trim().split_once(' ').expect("FILE (role)");
            (
                file.to_string(),
                role.trim_matches(|c| c == '(' || c == ')').to_string(),
            )
        })
        .collect();
    let roles = ["cli", "bench", "study", "goldens"];
    for (file, role) in &listed {
        assert!(
            roles.contains(&role.as_str()),
            "xtask/src/{file}: role {role} is none of {roles:?}"
        );
    }
    let lines = |dir: &str| -> usize {
        common::files_under(&common::root().join(dir))
            .iter()
            .filter(|f| f.extension().is_some_and(|e| e == "rs") && f.components().any(|c| c.as_os_str() == "src"))
            .map(|f| std::fs::read_to_string(f).unwrap().lines().count())
            .sum()
    };
    for f in common::files_under(&common::root().join("xtask/src")) {
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        assert!(
            listed.iter().any(|(l, _)| *l == name),
            "xtask/src/{name} has no role in docs/architecture.md's xtask Files: line (stage work belongs in bake or a stage crate)"
        );
    }
    let (x, all) = (lines("xtask"), lines("xtask") + lines("crates"));
    assert!(
        x * 100 <= all * 15,
        "xtask is {x} of {all} source lines ({:.1}%), over 15%: move stage work into bake or the stage crates",
        100.0 * x as f64 / all as f64
    );
    // xtask drives the stages through bake: it never builds a stage's
    // structure itself outside the studies.
    for (file, role) in &listed {
        if role == "study" || role == "bench" {
            continue;
        }
        let text = std::fs::read_to_string(common::root().join("xtask/src").join(file)).unwrap();
        for call in [
            "FaceClusters::build",
            "Solver::new",
            "RayScene::build",
            "VolumeHierarchy::build",
            "atlas::pack",
            "write_scene_glb",
        ] {
            assert!(
                !text.contains(call),
                "xtask/src/{file} calls {call}: stage work belongs in bake"
            );
        }
    }
}
