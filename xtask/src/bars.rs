//! Progress bars for the command line: the `bake` library's
//! [`Progress`] drawn with indicatif (a bar with an ETA where a task has a
//! count, a spinner where it has none).

use std::sync::Mutex;

use bake::progress::{Progress, Reporter};
use indicatif::{ProgressBar, ProgressStyle};

/// Draws each task as it runs; warnings print above the bar.
#[derive(Default)]
pub struct Bars {
    bar: Mutex<Option<ProgressBar>>,
}

impl Bars {
    /// A [`Reporter`] drawing bars, or a silent one when `quiet`.
    pub fn reporter(quiet: bool) -> Reporter {
        if quiet {
            Reporter::default()
        } else {
            Reporter::new(Bars::default())
        }
    }

    fn with(&self, f: impl FnOnce(&ProgressBar)) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            f(b)
        }
    }
}

impl Progress for Bars {
    fn begin(&self, task: &str, total: Option<u64>, unit: &str) {
        let pb = match total {
            Some(n) => {
                let pb = ProgressBar::new(n);
                let t = format!("{task} [{{bar:40}}] {{human_pos}}/{{human_len}} {unit}, ETA {{eta}} {{msg}}");
                if let Ok(s) = ProgressStyle::with_template(&t) {
                    pb.set_style(s.progress_chars("=> "));
                }
                pb
            }
            None => {
                let pb = ProgressBar::new_spinner();
                if let Ok(s) = ProgressStyle::with_template("{spinner} {msg} {elapsed}") {
                    pb.set_style(s);
                }
                pb.set_message(task.to_string());
                pb.enable_steady_tick(std::time::Duration::from_millis(120));
                pb
            }
        };
        if let Some(old) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).replace(pb) {
            old.finish_and_clear();
        }
    }

    fn set_total(&self, total: u64) {
        self.with(|b| b.set_length(total));
    }

    fn advance(&self, n: u64) {
        self.with(|b| b.inc(n));
    }

    fn note(&self, note: &str) {
        self.with(|b| b.set_message(note.to_string()));
    }

    fn end(&self) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            b.finish_and_clear();
        }
    }

    fn warning(&self, message: &str) {
        let mut shown = false;
        self.with(|b| {
            b.suspend(|| eprintln!("warning: {message}"));
            shown = true;
        });
        if !shown {
            eprintln!("warning: {message}");
        }
    }

    fn info(&self, message: &str) {
        eprintln!("{message}");
    }
}
