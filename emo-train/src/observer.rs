//! The command line's view of a long run: a progress bar per phase with its ETA, and every
//! metrics record appended to a JSONL file as it arrives (a log: readable while the run goes).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

use crate::model::train::Observer;

/// Progress bars on stderr and a metrics file.
#[derive(Debug)]
pub struct Console {
    bar: Option<ProgressBar>,
    metrics: Option<BufWriter<File>>,
    quiet: bool,
}

impl Console {
    /// Writes metrics to `metrics_path` (appending when `append`, as a resumed run does, else
    /// truncating it); `quiet` hides the bars.
    pub fn new(metrics_path: &Path, quiet: bool, append: bool) -> std::io::Result<Console> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(metrics_path)?;
        Ok(Console { bar: None, metrics: Some(BufWriter::new(file)), quiet })
    }

    fn finish_bar(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

impl Observer for Console {
    fn phase(&mut self, name: &str, total: u64) {
        self.finish_bar();
        if self.quiet {
            return;
        }
        let bar = ProgressBar::new(total);
        let style = ProgressStyle::with_template(
            "{msg:22} [{bar:40}] {pos}/{len} {elapsed_precise} ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        bar.set_message(name.to_string());
        self.bar = Some(bar);
    }

    fn advance(&mut self, n: u64) {
        if let Some(bar) = &self.bar {
            bar.inc(n);
        }
    }

    fn record(&mut self, record: &serde_json::Value) {
        if let Some(w) = &mut self.metrics {
            // A metrics line that cannot be written is reported once, then the file is dropped.
            if writeln!(w, "{record}").and_then(|_| w.flush()).is_err() {
                eprintln!("warning: cannot write the metrics file; continuing without it");
                self.metrics = None;
            }
        }
    }

    fn message(&mut self, text: &str) {
        // A bar draws nothing when stderr is not a terminal, and prints nothing either.
        match &self.bar {
            Some(bar) if !bar.is_hidden() => bar.println(text),
            _ => eprintln!("{text}"),
        }
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        self.finish_bar();
    }
}
