//! Content-addressed stage caches: each stage's result is stored under a
//! key that hashes exactly the inputs and parameters the stage reads, so a
//! later bake that changes something else finds it and skips the stage.
//!
//! A cache file is `DIR/STAGE/KEY.bin`:
//!
//! | bytes | what |
//! |---|---|
//! | 8 | magic `RLBCACHE` |
//! | 4 | format version ([`FORMAT`]), little-endian |
//! | 1 + n | stage name |
//! | 32 | the key (BLAKE3) |
//! | 8 | payload length |
//! | 32 | BLAKE3 of the payload |
//! | … | payload (postcard) |
//!
//! A file that is short, has another magic, format, stage or key, a
//! payload of another length or checksum, or that does not decode, is
//! reported, removed and recomputed: never trusted. Files are written
//! atomically (temporary file, then rename), so a killed bake leaves either
//! a whole entry or none.
//!
//! Keys hash the build too (the executable's size and modification time):
//! a rebuilt baker never reads what an older build computed.

use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{de::DeserializeOwned, Serialize};

/// The cache file format; bump when the header or a payload type changes.
pub const FORMAT: u32 = 2;

const MAGIC: &[u8; 8] = b"RLBCACHE";

/// A stage's content key.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key(pub [u8; 32]);

impl Key {
    /// Lowercase hex, for file names and reports.
    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

impl Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", &self.hex()[..16])
    }
}

/// Builds a [`Key`] from labelled inputs. Every input is length-prefixed,
/// so no two different input lists hash alike by concatenation.
pub struct KeyBuilder(blake3::Hasher);

impl KeyBuilder {
    /// A key for `stage`, over the format and this build.
    pub fn new(stage: &str) -> Self {
        let mut h = blake3::Hasher::new();
        h.update(MAGIC);
        h.update(&FORMAT.to_le_bytes());
        h.update(build_fingerprint().as_bytes());
        let mut k = KeyBuilder(h);
        k.bytes("stage", stage.as_bytes());
        k
    }

    /// Raw bytes.
    pub fn bytes(&mut self, label: &str, b: &[u8]) -> &mut Self {
        self.0.update(&(label.len() as u64).to_le_bytes());
        self.0.update(label.as_bytes());
        self.0.update(&(b.len() as u64).to_le_bytes());
        self.0.update(b);
        self
    }

    /// A slice of `f32`s, bit for bit.
    pub fn f32s(&mut self, label: &str, v: impl IntoIterator<Item = f32>) -> &mut Self {
        let b: Vec<u8> = v.into_iter().flat_map(f32::to_le_bytes).collect();
        self.bytes(label, &b)
    }

    /// A slice of `u32`s.
    pub fn u32s(&mut self, label: &str, v: impl IntoIterator<Item = u32>) -> &mut Self {
        let b: Vec<u8> = v.into_iter().flat_map(u32::to_le_bytes).collect();
        self.bytes(label, &b)
    }

    /// A value by its `Debug` text (exact for floats: Rust prints the
    /// shortest text that reads back to the same bits).
    pub fn debug(&mut self, label: &str, v: &impl Debug) -> &mut Self {
        self.bytes(label, format!("{v:?}").as_bytes())
    }

    /// Another key (a stage built on another's result).
    pub fn key(&mut self, label: &str, k: &Key) -> &mut Self {
        self.bytes(label, &k.0)
    }

    /// The key.
    pub fn finish(&self) -> Key {
        Key(*self.0.finalize().as_bytes())
    }
}

/// The build's identity: crate version, executable size and modification time.
pub fn build_fingerprint() -> &'static str {
    static FP: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    FP.get_or_init(|| {
        let exe = std::env::current_exe().ok();
        let meta = exe.as_ref().and_then(|e| std::fs::metadata(e).ok());
        let (len, mtime) = meta.map_or((0, 0), |m| {
            let t = m
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos());
            (m.len(), t)
        });
        format!("{} {len} {mtime}", env!("CARGO_PKG_VERSION"))
    })
}

/// What a lookup found.
pub enum Lookup<T> {
    /// A valid entry.
    Hit(T),
    /// No entry.
    Miss,
    /// An entry that failed a check (removed): why.
    Invalid(String),
}

/// How a stage got its result, for the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Read from the cache.
    Reused,
    /// Computed (no entry, or caching off).
    Computed,
    /// An entry was there but failed a check; computed again.
    Recomputed,
    /// Not needed: a later stage's result was reused.
    Skipped,
}

/// One stage's line in `report.json`'s `cache` list.
#[derive(Clone, Debug, Serialize)]
pub struct CacheEvent {
    /// The stage (and item: `cluster/NAME`, `charts`).
    pub stage: String,
    /// What happened.
    pub outcome: Outcome,
    /// Entries involved (meshes, surfaces).
    pub items: usize,
    /// Of which reused.
    pub reused: usize,
    /// Why entries were recomputed, when some failed their checks.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub problems: Vec<String>,
}

/// A cache folder, or none (caching off: every lookup misses, nothing is stored).
#[derive(Debug, Default)]
pub struct Cache {
    dir: Option<PathBuf>,
    problems: Mutex<Vec<String>>,
}

impl Cache {
    /// A cache in `dir`.
    pub fn at(dir: impl Into<PathBuf>) -> Self {
        Cache {
            dir: Some(dir.into()),
            problems: Mutex::default(),
        }
    }

    /// Caching off.
    pub fn off() -> Self {
        Cache::default()
    }

    /// The folder, when caching is on.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    fn path(&self, stage: &str, key: &Key) -> Option<PathBuf> {
        self.dir
            .as_ref()
            .map(|d| d.join(stage).join(format!("{}.bin", key.hex())))
    }

    /// Looks `key` up in `stage`; an invalid entry is removed and its
    /// problem recorded (see [`Cache::take_problems`]).
    pub fn load<T: DeserializeOwned>(&self, stage: &str, key: &Key) -> Lookup<T> {
        let Some(path) = self.path(stage, key) else {
            return Lookup::Miss;
        };
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Lookup::Miss,
            Err(e) => return self.invalid(&path, format!("unreadable: {e}")),
        };
        match decode(&bytes, stage, key) {
            Ok(v) => {
                // Recently used entries survive pruning.
                if let Ok(f) = std::fs::File::options().append(true).open(&path) {
                    let _ = f.set_modified(std::time::SystemTime::now());
                }
                Lookup::Hit(v)
            }
            Err(why) => self.invalid(&path, why),
        }
    }

    fn invalid<T>(&self, path: &Path, why: String) -> Lookup<T> {
        let msg = format!("{}: {why}; recomputing", path.display());
        let _ = std::fs::remove_file(path);
        self.problems.lock().expect("not poisoned").push(msg.clone());
        Lookup::Invalid(msg)
    }

    /// Stores `value` under `key` in `stage`, atomically. A failure to
    /// write is a warning (the bake goes on), returned as text.
    pub fn store<T: Serialize>(&self, stage: &str, key: &Key, value: &T) -> Option<String> {
        let path = self.path(stage, key)?;
        let payload = match postcard::to_stdvec(value) {
            Ok(p) => p,
            Err(e) => return Some(format!("cache {stage}: not stored: {e}")),
        };
        let bytes = encode(stage, key, &payload);
        crate::pipeline::write_atomic(&path, &bytes)
            .err()
            .map(|e| format!("cache {stage}: not stored: {e:#}"))
    }

    /// Removes the least recently used entries until the cache holds at
    /// most `max_bytes`; returns (entries removed, bytes freed). Entries a
    /// rebuilt baker can no longer read (their keys cover the build) age
    /// out this way.
    pub fn prune(&self, max_bytes: u64) -> (usize, u64) {
        let Some(dir) = &self.dir else { return (0, 0) };
        let mut entries: Vec<(std::time::SystemTime, u64, PathBuf)> = Vec::new();
        for stage in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            for e in std::fs::read_dir(stage.path()).into_iter().flatten().flatten() {
                let path = e.path();
                if path.extension().is_some_and(|x| x == "bin") {
                    if let Ok(m) = e.metadata() {
                        entries.push((m.modified().unwrap_or(std::time::UNIX_EPOCH), m.len(), path));
                    }
                }
            }
        }
        let mut total: u64 = entries.iter().map(|e| e.1).sum();
        entries.sort();
        let (mut removed, mut freed) = (0, 0);
        for (_, len, path) in entries {
            if total <= max_bytes {
                break;
            }
            if std::fs::remove_file(&path).is_ok() {
                total -= len;
                freed += len;
                removed += 1;
            }
        }
        (removed, freed)
    }

    /// The problems found since the last call.
    pub fn take_problems(&self) -> Vec<String> {
        std::mem::take(&mut *self.problems.lock().expect("not poisoned"))
    }
}

fn encode(stage: &str, key: &Key, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 96);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT.to_le_bytes());
    out.push(stage.len() as u8);
    out.extend_from_slice(stage.as_bytes());
    out.extend_from_slice(&key.0);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(blake3::hash(payload).as_bytes());
    out.extend_from_slice(payload);
    out
}

fn decode<T: DeserializeOwned>(bytes: &[u8], stage: &str, key: &Key) -> Result<T, String> {
    let mut at = 0usize;
    let mut take = |n: usize| -> Result<&[u8], String> {
        let s = bytes
            .get(at..at + n)
            .ok_or_else(|| format!("truncated: {} bytes, header needs more", bytes.len()))?;
        at += n;
        Ok(s)
    };
    if take(8)? != MAGIC {
        return Err("not a cache file (wrong magic)".into());
    }
    let format = u32::from_le_bytes(take(4)?.try_into().expect("4 bytes"));
    if format != FORMAT {
        return Err(format!("outdated: format {format}, this build reads {FORMAT}"));
    }
    let n = take(1)?[0] as usize;
    let name = take(n)?;
    if name != stage.as_bytes() {
        return Err(format!(
            "holds stage '{}', not '{stage}'",
            String::from_utf8_lossy(name)
        ));
    }
    if take(32)? != key.0 {
        return Err("holds another key".into());
    }
    let len = u64::from_le_bytes(take(8)?.try_into().expect("8 bytes"));
    let sum: [u8; 32] = take(32)?.try_into().expect("32 bytes");
    let payload = &bytes[at..];
    if payload.len() as u64 != len {
        return Err(format!(
            "truncated: payload of {} bytes, the header says {len}",
            payload.len()
        ));
    }
    if blake3::hash(payload).as_bytes() != &sum {
        return Err("corrupted: checksum mismatch".into());
    }
    postcard::from_bytes(payload).map_err(|e| format!("undecodable payload: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("cache-unit-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn keys_separate_their_inputs() {
        let a = KeyBuilder::new("s").bytes("x", b"ab").bytes("y", b"c").finish();
        let b = KeyBuilder::new("s").bytes("x", b"a").bytes("y", b"bc").finish();
        let c = KeyBuilder::new("t").bytes("x", b"ab").bytes("y", b"c").finish();
        assert!(a != b && a != c);
        assert!(a == KeyBuilder::new("s").bytes("x", b"ab").bytes("y", b"c").finish());
        let z = KeyBuilder::new("s").f32s("v", [0.0]).finish();
        assert!(z != KeyBuilder::new("s").f32s("v", [-0.0]).finish(), "bits, not values");
    }

    #[test]
    fn every_damaged_entry_is_caught_and_removed() {
        let d = dir("damaged");
        let cache = Cache::at(&d);
        let key = KeyBuilder::new("solve").bytes("x", b"1").finish();
        let value: Vec<(u32, f64)> = (0..100).map(|i| (i, i as f64 * 0.5)).collect();
        assert!(cache.store("solve", &key, &value).is_none());
        let path = d.join("solve").join(format!("{}.bin", key.hex()));
        let good = std::fs::read(&path).unwrap();
        assert!(matches!(cache.load::<Vec<(u32, f64)>>("solve", &key), Lookup::Hit(v) if v == value));
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 1;
        let mut outdated = good.clone();
        outdated[8] = FORMAT as u8 + 1;
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (good[..good.len() - 7].to_vec(), "truncated"),
            (good[..20].to_vec(), "truncated"),
            (Vec::new(), "truncated"),
            (flipped, "corrupted"),
            (outdated, "outdated"),
            (b"garbage garbage garbage".to_vec(), "wrong magic"),
        ];
        for (bytes, why) in cases {
            std::fs::write(&path, &bytes).unwrap();
            match cache.load::<Vec<(u32, f64)>>("solve", &key) {
                Lookup::Invalid(msg) => assert!(msg.contains(why), "{msg} (expected {why})"),
                _ => panic!("a damaged entry ({why}) was not caught"),
            }
            assert!(!path.exists(), "the damaged entry is removed");
        }
        assert_eq!(cache.take_problems().len(), 6);
        // Another stage's or key's file under this name is not trusted either.
        let other = KeyBuilder::new("solve").bytes("x", b"2").finish();
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, encode("solve", &other, &postcard::to_stdvec(&value).unwrap())).unwrap();
        assert!(
            matches!(cache.load::<Vec<(u32, f64)>>("solve", &key), Lookup::Invalid(m) if m.contains("another key"))
        );
        // A payload of the wrong type does not decode.
        std::fs::write(&path, encode("solve", &key, &[0xff; 3])).unwrap();
        assert!(
            matches!(cache.load::<Vec<(u32, f64)>>("solve", &key), Lookup::Invalid(m) if m.contains("undecodable"))
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn pruning_removes_the_least_recently_used_first() {
        let d = dir("prune");
        let cache = Cache::at(&d);
        let keys: Vec<Key> = (0..4u8)
            .map(|i| KeyBuilder::new("s").bytes("i", &[i]).finish())
            .collect();
        let big = vec![7u8; 10_000];
        for k in &keys {
            assert!(cache.store("s", k, &big).is_none());
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        // Reading the oldest makes it the most recent.
        assert!(matches!(cache.load::<Vec<u8>>("s", &keys[0]), Lookup::Hit(_)));
        let (removed, freed) = cache.prune(25_000);
        assert_eq!(removed, 2);
        assert!(freed >= 20_000);
        assert!(
            matches!(cache.load::<Vec<u8>>("s", &keys[0]), Lookup::Hit(_)),
            "recently read: kept"
        );
        assert!(
            matches!(cache.load::<Vec<u8>>("s", &keys[1]), Lookup::Miss),
            "oldest: removed"
        );
        assert!(
            matches!(cache.load::<Vec<u8>>("s", &keys[3]), Lookup::Hit(_)),
            "newest: kept"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn caching_off_stores_nothing() {
        let cache = Cache::off();
        let key = KeyBuilder::new("x").finish();
        assert!(cache.store("x", &key, &1u32).is_none());
        assert!(matches!(cache.load::<u32>("x", &key), Lookup::Miss));
    }
}
