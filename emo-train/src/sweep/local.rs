//! Running a sweep's cells on this machine, `jobs` at a time, each `emo-train pipeline` in its
//! own process with its output in the cell's `log.txt`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use super::{cell_state, lock_file, lock_text, Cell, CellState, Plan, SweepError};
use crate::output::write_atomic;

/// What the sweep did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SweepSummary {
    /// Cells finished by an earlier run of the sweep and kept.
    pub kept: Vec<String>,
    /// Cells this run finished.
    pub finished: Vec<String>,
    /// Cells another process was running (left to it).
    pub running_elsewhere: Vec<String>,
    /// Cells whose run failed, with the end of its log.
    pub failed: Vec<(String, String)>,
    /// Seconds from start to end.
    pub seconds: f64,
}

/// What the sweep reports while it runs (the console's progress view, or nothing).
pub trait SweepObserver {
    /// `total` cells, `done` of them already finished.
    fn start(&mut self, total: usize, done: usize);
    /// A cell's run started.
    fn started(&mut self, cell: &Cell);
    /// The latest state of a running cell, about once a second (its last metrics record).
    fn progress(&mut self, cell: &Cell, line: &str);
    /// A cell's run ended; `error` is the end of its log when it failed.
    fn ended(&mut self, cell: &Cell, error: Option<&str>);
}

/// An observer that says nothing.
#[derive(Debug)]
pub struct Silent;

impl SweepObserver for Silent {
    fn start(&mut self, _: usize, _: usize) {}
    fn started(&mut self, _: &Cell) {}
    fn progress(&mut self, _: &Cell, _: &str) {}
    fn ended(&mut self, _: &Cell, _: Option<&str>) {}
}

/// Starts `cell`'s pipeline with `exe` (the `emo-train` binary), its output to `log` (or this
/// process's own when `None`), and writes the cell's lock.
fn spawn(plan: &Plan, cell: &Cell, exe: &Path, log: Option<&Path>) -> Result<Child, SweepError> {
    let spawn_err = |reason: String| SweepError::Spawn { what: cell.name.clone(), reason };
    let mut cmd = Command::new(exe);
    cmd.args(plan.pipeline_args(cell)).stdin(Stdio::null());
    if let Some(log) = log {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .map_err(|e| spawn_err(format!("{}: {e}", log.display())))?;
        let err = file.try_clone().map_err(|e| spawn_err(e.to_string()))?;
        cmd.stdout(file).stderr(err);
    }
    let child = cmd.spawn().map_err(|e| spawn_err(format!("{}: {e}", exe.display())))?;
    write_atomic(&lock_file(plan, cell), lock_text(child.id()).as_bytes())?;
    Ok(child)
}

/// The last `n` lines of `path` (empty when it cannot be read).
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// One line saying where a cell is: the phase and count of its last metrics record ("-" when
/// it has none).
pub fn where_it_is(metrics: &Path) -> String {
    let last = tail(metrics, 1);
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&last) else {
        return "-".into();
    };
    let phase = v["phase"].as_str().unwrap_or("?");
    let count = ["epoch", "step", "member"]
        .iter()
        .find_map(|k| v[*k].as_u64().map(|n| format!(" {k} {n}")))
        .unwrap_or_default();
    let score = v["eval"]["score"]
        .as_f64()
        .map(|s| format!(", score {s:.1}"))
        .or_else(|| v["eval"]["return_mean"].as_f64().map(|r| format!(", return {r:.1}")))
        .unwrap_or_default();
    format!("{phase}{count}{score}")
}

fn log_of(plan: &Plan, cell: &Cell) -> PathBuf {
    plan.dir.join(&cell.name).join("log.txt")
}

fn finish(plan: &Plan, cell: &Cell, status: std::io::Result<ExitStatus>) -> Result<(), String> {
    let _ = std::fs::remove_file(lock_file(plan, cell));
    match status {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => Err(format!(
            "{s}; the end of {}:\n{}",
            log_of(plan, cell).display(),
            tail(&log_of(plan, cell), 5)
        )),
        Err(e) => Err(e.to_string()),
    }
}

/// Runs every unfinished cell of `plan`, `jobs` at a time, with `exe` as `emo-train`.
pub fn run_local(
    plan: &Plan,
    exe: &Path,
    jobs: usize,
    observer: &mut dyn SweepObserver,
) -> Result<SweepSummary, SweepError> {
    let start = Instant::now();
    let mut summary = SweepSummary::default();
    let mut queue: std::collections::VecDeque<&Cell> = std::collections::VecDeque::new();
    for cell in &plan.cells {
        match cell_state(plan, cell) {
            CellState::Finished => summary.kept.push(cell.name.clone()),
            CellState::Running(_) => summary.running_elsewhere.push(cell.name.clone()),
            CellState::Unfinished => queue.push_back(cell),
        }
    }
    observer.start(plan.cells.len(), summary.kept.len());
    let mut running: Vec<(&Cell, Child)> = Vec::new();
    let mut last_progress = Instant::now();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs.max(1) {
            let Some(cell) = queue.pop_front() else { break };
            match spawn(plan, cell, exe, Some(&log_of(plan, cell))) {
                Ok(child) => {
                    observer.started(cell);
                    running.push((cell, child));
                }
                Err(e) => {
                    observer.ended(cell, Some(&e.to_string()));
                    summary.failed.push((cell.name.clone(), e.to_string()));
                }
            }
        }
        let mut i = 0;
        while i < running.len() {
            match running[i].1.try_wait() {
                Ok(None) => i += 1,
                status => {
                    let (cell, _) = running.swap_remove(i);
                    let status = status.map(|s| s.unwrap_or_default());
                    match finish(plan, cell, status) {
                        Ok(()) => {
                            observer.ended(cell, None);
                            summary.finished.push(cell.name.clone());
                        }
                        Err(e) => {
                            observer.ended(cell, Some(&e));
                            summary.failed.push((cell.name.clone(), e));
                        }
                    }
                }
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(1) {
            for (cell, _) in &running {
                observer.progress(cell, &where_it_is(&plan.folder(cell).metrics()));
            }
            last_progress = Instant::now();
        }
        if !running.is_empty() {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// Runs cell `index` of the sweep in `plan.dir` to its end, its output on this process's own
/// (what a Slurm task does); returns whether it finished. A finished cell is left as it is.
pub fn run_cell(plan: &Plan, index: usize, exe: &Path) -> Result<bool, SweepError> {
    let cell = plan.cells.get(index).ok_or_else(|| SweepError::NoCell {
        index,
        dir: plan.dir.clone(),
        cells: plan.cells.len(),
    })?;
    match cell_state(plan, cell) {
        CellState::Finished => {
            println!("{}: finished earlier, kept", cell.name);
            return Ok(true);
        }
        CellState::Running(pid) => {
            println!("{}: process {pid} is running it; left to it", cell.name);
            return Ok(false);
        }
        CellState::Unfinished => {}
    }
    println!("{}: emo-train {}", cell.name, shell_words(&plan.pipeline_args(cell)));
    let mut child = spawn(plan, cell, exe, None)?;
    let status = child.wait();
    match finish(plan, cell, status) {
        Ok(()) => Ok(true),
        Err(e) => {
            eprintln!("{}: {e}", cell.name);
            Ok(false)
        }
    }
}

/// Arguments as one line to read (not to be parsed back).
pub fn shell_words(args: &[std::ffi::OsString]) -> String {
    args.iter().map(|a| a.to_string_lossy().into_owned()).collect::<Vec<_>>().join(" ")
}
