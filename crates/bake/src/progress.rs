//! How a running bake reports what it is doing, without drawing anything
//! itself: the CLI turns these calls into progress bars, a library user
//! may log them or ignore them ([`Silent`]).

use std::fmt;
use std::sync::Arc;

/// Receives a bake's progress. Tasks run one after another, never nested;
/// [`Progress::advance`] may be called from several threads at once.
pub trait Progress: Send + Sync {
    /// A task begins: `total` steps counted in `unit` (`None`: a task
    /// without a count, such as loading).
    fn begin(&self, task: &str, total: Option<u64>, unit: &str) {
        let _ = (task, total, unit);
    }
    /// The current task's total changed (the solve's count of iterations
    /// is an estimate).
    fn set_total(&self, total: u64) {
        let _ = total;
    }
    /// `n` more steps of the current task are done.
    fn advance(&self, n: u64) {
        let _ = n;
    }
    /// A short note on the current task (links so far, the last change).
    fn note(&self, note: &str) {
        let _ = note;
    }
    /// The current task ended.
    fn end(&self) {}
    /// Something the user should know that does not stop the bake (a cache
    /// entry that could not be written, a mesh fixed up on load). The
    /// default prints it to stderr.
    fn warning(&self, message: &str) {
        eprintln!("warning: {message}");
    }
    /// A remark on the bake that is not a warning (the cache pruned). The
    /// default drops it.
    fn info(&self, message: &str) {
        let _ = message;
    }
}

/// No progress shown; warnings still go to stderr.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {}

/// A shared [`Progress`], for options structs that are cloned and printed.
#[derive(Clone)]
pub struct Reporter(pub Arc<dyn Progress>);

impl Reporter {
    /// Wraps a progress sink.
    pub fn new(p: impl Progress + 'static) -> Self {
        Reporter(Arc::new(p))
    }
}

impl Default for Reporter {
    fn default() -> Self {
        Reporter(Arc::new(Silent))
    }
}

impl fmt::Debug for Reporter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Reporter")
    }
}

impl std::ops::Deref for Reporter {
    type Target = dyn Progress;
    fn deref(&self) -> &Self::Target {
        &*self.0
    }
}

/// Ends the task when dropped, on every return path.
pub(crate) struct TaskGuard<'a>(pub &'a dyn Progress);

impl Drop for TaskGuard<'_> {
    fn drop(&mut self) {
        self.0.end();
    }
}

/// Begins a task and returns the guard that ends it.
pub(crate) fn task<'a>(p: &'a dyn Progress, name: &str, total: Option<u64>, unit: &str) -> TaskGuard<'a> {
    p.begin(name, total, unit);
    TaskGuard(p)
}
