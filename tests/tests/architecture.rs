//! House rules as plain tests: the dependency allow-lists of
//! `docs/architecture.md`, module docs, and no ignored tests.

mod common;

use std::collections::BTreeSet;

fn allowed_from_doc() -> Vec<(String, BTreeSet<String>)> {
    let doc = std::fs::read_to_string(common::root().join("docs/architecture.md")).unwrap();
    let mut out = Vec::new();
    let mut current: Option<String> = None;
    for line in doc.lines() {
        if let Some(rest) = line.strip_prefix("## `") {
            current = rest.split('`').next().map(str::to_string);
        }
        if let Some(list) = line.strip_prefix("Allowed dependencies:") {
            let name = current
                .clone()
                .expect("an Allowed dependencies line outside a crate section");
            let set = list
                .split(',')
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect();
            out.push((name, set));
        }
    }
    out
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
