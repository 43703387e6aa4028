//! The command line's view of a long run: a progress bar per phase with its ETA (plain lines
//! instead where stderr is not a terminal, [`crate::plain_progress`]), and every metrics record
//! appended to a JSONL file as it arrives (a log: readable while the run goes).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use crate::model::train::Observer;
use crate::plain_progress::PlainProgress;

/// Progress bars (or plain lines) on stderr and a metrics file.
#[derive(Debug)]
pub struct Console {
    bar: Option<ProgressBar>,
    /// The current phase's plain lines, when stderr is not a terminal and not quiet.
    plain: Option<PlainProgress>,
    metrics: Option<BufWriter<File>>,
    path: std::path::PathBuf,
    quiet: bool,
}

impl Console {
    /// Writes metrics to `metrics_path` (appending when `append`, as a resumed run does, else
    /// truncating it); `quiet` hides the bars.
    pub fn new(metrics_path: &Path, quiet: bool, append: bool) -> std::io::Result<Console> {
        if append {
            drop_partial_line(metrics_path)?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(metrics_path)?;
        Ok(Console {
            bar: None,
            plain: None,
            metrics: Some(BufWriter::new(file)),
            path: metrics_path.into(),
            quiet,
        })
    }

    fn finish_bar(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        if let Some(line) = self.plain.take().and_then(|p| p.finish(Instant::now())) {
            eprintln!("{line}");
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
        if bar.is_hidden() {
            let (plain, line) = PlainProgress::start(name, total, Instant::now());
            eprintln!("{line}");
            self.plain = Some(plain);
        }
        self.bar = Some(bar);
    }

    fn advance(&mut self, n: u64) {
        if let Some(bar) = &self.bar {
            bar.inc(n);
        }
        if let Some(line) = self.plain.as_mut().and_then(|p| p.advance(n, Instant::now())) {
            eprintln!("{line}");
        }
    }

    fn resumed_at(&mut self, done: u64) {
        if done == 0 {
            return; // a run started afresh: nothing was taken over
        }
        if let Some(bar) = &self.bar {
            bar.inc(done);
            // The bar's ETA is measured from here, not over the resumed run's work.
            bar.reset_eta();
        }
        if let Some(plain) = &mut self.plain {
            plain.resumed_at(done, Instant::now());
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

    fn metrics_file(&self) -> Option<&Path> {
        self.metrics.is_some().then_some(self.path.as_path())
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

/// Cuts a metrics file back to its last complete line: a run killed mid-write leaves half a
/// JSON record, which a resumed run must not append after.
fn drop_partial_line(path: &Path) -> std::io::Result<()> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    };
    let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if keep < bytes.len() {
        std::fs::OpenOptions::new().write(true).open(path)?.set_len(keep as u64)?;
    }
    Ok(())
}

/// Cuts a metrics file back to `len` bytes (where a checkpoint was taken), if it is longer.
pub fn truncate_metrics(path: &Path, len: u64) -> std::io::Result<()> {
    let f = std::fs::OpenOptions::new().write(true).open(path)?;
    if f.metadata()?.len() > len {
        f.set_len(len)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::train::Observer;

    #[test]
    fn a_resumed_console_drops_a_cut_line_and_a_checkpoint_cuts_what_came_after() {
        let dir = std::env::temp_dir().join(format!("emo-console-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.jsonl");
        std::fs::write(&path, "{\"a\":1}\n{\"a\":2}\n{\"a\":").unwrap();
        let mut c = Console::new(&path, true, true).unwrap();
        c.record(&serde_json::json!({"a": 3}));
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "{\"a\":1}\n{\"a\":2}\n{\"a\":3}\n");
        assert_eq!(c.metrics_file(), Some(path.as_path()));
        // Back to where a checkpoint had the file: appends go on from there.
        truncate_metrics(&path, 8).unwrap();
        c.record(&serde_json::json!({"a": 4}));
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"a\":1}\n{\"a\":4}\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
