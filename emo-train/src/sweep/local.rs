//! Running a sweep's cells on this machine, `jobs` at a time, each `emo-train pipeline` in its
//! own process with its output in the cell's `log.txt`.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use super::{cell_state, holds, lock_file, lock_text, Cell, CellState, Plan, SweepError};
use crate::output::write_atomic;

/// The `emo-train` a sweep's cells run: the file started, and the name each cell shows
/// under in `ps` and `pgrep` (its `argv[0]`). Cells started through `/proc/self/exe` would
/// otherwise show as "/proc/self/exe pipeline ...", and `pgrep -f emo-train` would not find
/// them.
#[derive(Debug, Clone, PartialEq)]
pub struct Binary {
    /// The file executed.
    pub file: PathBuf,
    /// The name it is started under.
    pub shown_as: OsString,
}

impl Binary {
    /// `file`, shown under its own path.
    pub fn new(file: impl Into<PathBuf>) -> Binary {
        let file = file.into();
        Binary { shown_as: file.clone().into_os_string(), file }
    }
}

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

/// What [`claim`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Claim {
    /// This process holds the cell's lock now.
    Taken,
    /// The cell's `report.json` is written.
    Finished,
    /// Another live process holds its lock.
    Elsewhere,
}

/// How long a claim waits for the sweep's claim mutex before it says why it cannot start the
/// cell. A claim holds it for the few file operations of one cell, so a wait this long means a
/// holder stopped in the middle (`kill -STOP`) or a lock server that no longer answers.
const CLAIM_WAIT: Duration = Duration::from_secs(60);

/// The sweep's claim mutex: an exclusive advisory lock (`flock`) on `sweep.claim` in the
/// sweep's folder, held while a process decides that a cell's lock is stale and replaces it,
/// and while a run's end removes its lock. Without it, two sweeps that found one stale lock in
/// the same instant could both take the cell: the later one's removal of the stale lock met
/// the earlier one's new lock, and both ran. The mutex is released when the file is closed
/// (the guard dropped), also when its process dies.
///
/// `None` where the filesystem has no such locks (a cluster filesystem mounted without them,
/// NFS without its lock daemon): claims then go on as they did before the mutex (a free cell is
/// still taken by one sweep only; two that find one stale lock in the same instant can both
/// take it), rather than no cell ever starting. The file is opened read-only where it cannot be
/// written (another user's sweep made it): `flock` needs no write access.
fn claim_mutex(plan: &Plan) -> Result<Option<std::fs::File>, String> {
    let path = plan.dir.join("sweep.claim");
    let mut options = std::fs::OpenOptions::new();
    options.create(true).truncate(false).write(true);
    let file = match options.open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
            std::fs::File::open(&path).map_err(|e| format!("{}: {e}", path.display()))?
        }
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let start = Instant::now();
    loop {
        match file.try_lock() {
            Ok(()) => return Ok(Some(file)),
            Err(std::fs::TryLockError::WouldBlock) if start.elapsed() < CLAIM_WAIT => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(format!(
                    "{}: held by another process for {} s (a sweep stopped while claiming a cell?)",
                    path.display(),
                    CLAIM_WAIT.as_secs()
                ))
            }
            Err(std::fs::TryLockError::Error(e)) if no_locks_here(&e) => return Ok(None),
            Err(std::fs::TryLockError::Error(e)) => return Err(format!("{}: {e}", path.display())),
        }
    }
}

/// Whether `flock` failed because the filesystem has no locks (rather than for a reason to
/// report): ENOSYS and EOPNOTSUPP (a filesystem without them), ENOLCK (NFS without its lock
/// daemon).
fn no_locks_here(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::Unsupported
        || matches!(e.raw_os_error(), Some(libc::ENOLCK | libc::EOPNOTSUPP | libc::ENOSYS))
}

/// Takes `cell`'s lock for this process just before its run starts.
///
/// The lock is made whole in a file of this process's own and then hard-linked into place,
/// which fails when a lock is there already: of two sweeps reaching a free cell at once, one
/// takes it, and neither ever reads a half-written lock. A lock there whose process is gone is
/// stale: it is removed and the link tried once more. That removal is done under the sweep's
/// claim mutex ([`claim_mutex`]), so no other claim can have replaced the stale lock with its
/// own meanwhile (where the filesystem has no locks, two sweeps that find one stale lock in the
/// same instant can both take the cell).
fn claim(plan: &Plan, cell: &Cell) -> Result<Claim, SweepError> {
    let lock = lock_file(plan, cell);
    let mine = lock.with_file_name(format!("sweep.lock.{}", std::process::id()));
    let failed = |reason: String| SweepError::Spawn {
        what: cell.name.clone(),
        reason: format!("cannot take its lock {}: {reason}", lock.display()),
    };
    // Held to the end of the claim.
    let _mutex = claim_mutex(plan)
        .map_err(|e| failed(format!("cannot take the sweep's claim mutex {e}")))?;
    let io = |e: std::io::Error| failed(e.to_string());
    for _ in 0..2 {
        match cell_state(plan, cell) {
            CellState::Finished => return Ok(Claim::Finished),
            CellState::Running(_) | CellState::RunningOn => return Ok(Claim::Elsewhere),
            CellState::Unfinished => {}
        }
        if let Some(parent) = lock.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        std::fs::write(&mine, lock_text(std::process::id())).map_err(io)?;
        let linked = std::fs::hard_link(&mine, &lock);
        let _ = std::fs::remove_file(&mine);
        match linked {
            Ok(()) => return Ok(Claim::Taken),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                // Unfinished with a lock there: stale, or another sweep's of a moment ago (one
                // of an emo-train before the mutex, or where there are no locks).
                if cell_state(plan, cell) == CellState::Unfinished {
                    let _ = std::fs::remove_file(&lock);
                }
            }
            Err(e) => return Err(io(e)),
        }
    }
    match cell_state(plan, cell) {
        CellState::Finished => Ok(Claim::Finished),
        _ => Ok(Claim::Elsewhere),
    }
}

/// Starts `cell`'s pipeline with `exe` (the `emo-train` binary), its output to `log` (or this
/// process's own when `None`), and writes the cell's lock.
fn spawn(plan: &Plan, cell: &Cell, exe: &Binary, log: Option<&Path>) -> Result<Child, SweepError> {
    let spawn_err = |reason: String| SweepError::Spawn { what: cell.name.clone(), reason };
    let mut cmd = Command::new(&exe.file);
    #[cfg(unix)]
    std::os::unix::process::CommandExt::arg0(&mut cmd, &exe.shown_as);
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
    let mut child = cmd.spawn().map_err(|e| spawn_err(format!("{}: {e}", exe.file.display())))?;
    if let Err(e) = write_atomic(&lock_file(plan, cell), lock_text(child.id()).as_bytes()) {
        // A run without its lock could be started a second time by another sweep: stopped.
        let _ = child.kill();
        let _ = child.wait();
        return Err(e.into());
    }
    Ok(child)
}

/// The last `n` lines of `path` (empty when it cannot be read).
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// One line saying where a cell is: the phase and count of its last metrics record, with the
/// stage's length where the record gives it ("policy epoch 117 of 200", "warm-up epoch 40 of
/// at most 200": the warm-up may stop early); "-" when it has none.
pub fn where_it_is(metrics: &Path) -> String {
    let last = tail(metrics, 1);
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&last) else {
        return "-".into();
    };
    let phase = v["phase"].as_str().unwrap_or("?");
    let of = v["epochs"]
        .as_u64()
        .or_else(|| v["steps"].as_u64())
        .map(|n| format!(" of {n}"))
        .or_else(|| v["max_epochs"].as_u64().map(|n| format!(" of at most {n}")))
        .unwrap_or_default();
    let count = ["epoch", "step", "member"]
        .iter()
        .find_map(|k| v[*k].as_u64().map(|n| format!(" {k} {n}{of}")))
        .unwrap_or_default();
    let score = v["eval"]["score"]
        .as_f64()
        .map(|s| format!(", score {s:.1}"))
        .or_else(|| v["eval"]["return_mean"].as_f64().map(|r| format!(", return {r:.1}")))
        .unwrap_or_default();
    format!("{phase}{count}{score}")
}

/// A finished cell's result from its `report.json`: the score (the mean of the last evaluations,
/// as every table gives it) and the final policy's; `None` when it cannot be read.
pub fn result_of(report: &Path) -> Option<String> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(report).ok()?).ok()?;
    let last = v["score_last"].as_u64().map_or(String::new(), |n| format!(" (last {n})"));
    let score = v["score"].as_f64()?;
    let final_eval = v["final_eval"]["score_mean"]
        .as_f64()
        .or_else(|| v["final_eval"]["return_mean"].as_f64())
        .map_or(String::new(), |f| format!(", final policy {f:.1}"));
    Some(format!("score {score:.1}{last}{final_eval}"))
}

fn log_of(plan: &Plan, cell: &Cell) -> PathBuf {
    plan.dir.join(&cell.name).join("log.txt")
}

fn finish(
    plan: &Plan,
    cell: &Cell,
    pid: u32,
    status: std::io::Result<ExitStatus>,
) -> Result<(), String> {
    // Only its own lock: one taken over meanwhile (the folder removed and the cell started
    // again) belongs to another run. Under the claim mutex, because the run's process is gone
    // and its lock is stale to every other sweep: one could replace it between this read and
    // the removal. Without the mutex (it cannot be opened) the lock is still removed.
    let _mutex = claim_mutex(plan).ok().flatten();
    let lock = lock_file(plan, cell);
    if std::fs::read_to_string(&lock).is_ok_and(|text| holds(&text, pid)) {
        let _ = std::fs::remove_file(&lock);
    }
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
    exe: &Binary,
    jobs: usize,
    observer: &mut dyn SweepObserver,
) -> Result<SweepSummary, SweepError> {
    let start = Instant::now();
    let mut summary = SweepSummary::default();
    let mut queue: std::collections::VecDeque<&Cell> = std::collections::VecDeque::new();
    for cell in &plan.cells {
        match cell_state(plan, cell) {
            CellState::Finished => summary.kept.push(cell.name.clone()),
            CellState::Running(_) | CellState::RunningOn => {
                summary.running_elsewhere.push(cell.name.clone())
            }
            CellState::Unfinished => queue.push_back(cell),
        }
    }
    observer.start(plan.cells.len(), summary.kept.len());
    let mut running: Vec<(&Cell, Child)> = Vec::new();
    let mut last_progress = Instant::now();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < jobs.max(1) {
            let Some(cell) = queue.pop_front() else { break };
            // The queue was planned at the start: another sweep may have taken or finished
            // this cell since.
            match claim(plan, cell) {
                Ok(Claim::Taken) => {}
                Ok(Claim::Finished) => {
                    summary.kept.push(cell.name.clone());
                    continue;
                }
                Ok(Claim::Elsewhere) => {
                    summary.running_elsewhere.push(cell.name.clone());
                    continue;
                }
                Err(e) => {
                    observer.ended(cell, Some(&e.to_string()));
                    summary.failed.push((cell.name.clone(), e.to_string()));
                    continue;
                }
            }
            match spawn(plan, cell, exe, Some(&log_of(plan, cell))) {
                Ok(child) => {
                    observer.started(cell);
                    running.push((cell, child));
                }
                Err(e) => {
                    let _ = std::fs::remove_file(lock_file(plan, cell));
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
                    let (cell, child) = running.swap_remove(i);
                    let status = status.map(|s| s.unwrap_or_default());
                    match finish(plan, cell, child.id(), status) {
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

/// Runs cell `which` of the sweep in `plan.dir` to its end, its output on this process's own
/// (what a Slurm task does); returns whether it finished. A finished cell is left as it is.
/// `which` is a cell's name, or a number that names no cell: its index in the plan (what the
/// scripts of emo-train before names were passed give).
pub fn run_cell(plan: &Plan, which: &str, exe: &Binary) -> Result<bool, SweepError> {
    let cell = plan
        .cells
        .iter()
        .find(|c| c.name == which)
        .or_else(|| which.parse::<usize>().ok().and_then(|i| plan.cells.get(i)))
        .ok_or_else(|| SweepError::NoCell {
            cell: which.to_string(),
            dir: plan.dir.clone(),
            cells: plan.cells.len(),
        })?;
    match claim(plan, cell)? {
        Claim::Finished => {
            println!("{}: finished earlier, kept", cell.name);
            return Ok(true);
        }
        Claim::Elsewhere => {
            let holder = std::fs::read_to_string(lock_file(plan, cell)).unwrap_or_default();
            println!(
                "{}: another process ({}) is running it; left to it",
                cell.name,
                holder.trim()
            );
            return Ok(false);
        }
        Claim::Taken => {}
    }
    println!("{}: emo-train {}", cell.name, shell_words(&plan.pipeline_args(cell)));
    let mut child = spawn(plan, cell, exe, None).inspect_err(|_| {
        let _ = std::fs::remove_file(lock_file(plan, cell));
    })?;
    let status = child.wait();
    match finish(plan, cell, child.id(), status) {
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test
    use super::*;
    use crate::pipeline::Method;
    use std::os::unix::fs::PermissionsExt;

    fn plan(tag: &str, names: &[&str]) -> Plan {
        let dir = std::env::temp_dir().join(format!("emo-sweep-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cells: Vec<Cell> = names
            .iter()
            .enumerate()
            .map(|(i, n)| Cell {
                name: (*n).into(),
                dataset: "d.hdf5".into(),
                env: "Pendulum-v1".into(),
                method: Method::Emo,
                seed: i as u64,
                overrides: vec![],
            })
            .collect();
        for c in &cells {
            std::fs::create_dir_all(dir.join(&c.name)).unwrap();
        }
        Plan { dir, preset: None, cells }
    }

    #[test]
    fn where_a_cell_is_names_its_stage_and_how_long_it_is() {
        let plan = plan("where", &["a"]);
        let metrics = plan.dir.join("a/metrics.jsonl");
        let at = |last: &str| {
            std::fs::write(&metrics, format!("{{\"phase\":\"warm-up\",\"epoch\":1}}\n{last}\n"))
                .unwrap();
            where_it_is(&metrics)
        };
        assert_eq!(
            at(r#"{"phase":"policy","epoch":117,"epochs":200,"eval":{"score":26.24}}"#),
            "policy epoch 117 of 200, score 26.2"
        );
        assert_eq!(at(r#"{"phase":"policy","epoch":3,"epochs":200}"#), "policy epoch 3 of 200");
        assert_eq!(
            at(r#"{"phase":"warm-up","epoch":40,"max_epochs":200}"#),
            "warm-up epoch 40 of at most 200"
        );
        assert_eq!(
            at(r#"{"phase":"regularise","step":5000,"steps":10000}"#),
            "regularise step 5000 of 10000"
        );
        // A log of an emo-train before the lengths were recorded: the count alone.
        assert_eq!(at(r#"{"phase":"policy","epoch":33}"#), "policy epoch 33");
        std::fs::remove_file(&metrics).unwrap();
        assert_eq!(where_it_is(&metrics), "-");
        let _ = std::fs::remove_dir_all(&plan.dir);
    }

    #[test]
    fn a_cell_taken_or_finished_by_another_sweep_after_planning_is_left_to_it() {
        let plan = plan("claim", &["a", "b", "c"]);
        // A live process standing for another sweep's run of cell b.
        let mut other = Command::new("sleep").arg("30").spawn().unwrap();
        // Its lock as written while it lives (the text records when it started).
        let other_lock = lock_text(other.id());
        // The `emo-train` this sweep runs: it records each cell it is started for and, while
        // running cell a, has "another sweep" take cell b and finish cell c.
        let calls = plan.dir.join("calls");
        let exe = plan.dir.join("fake-emo-train");
        std::fs::write(
            &exe,
            format!(
                "#!/bin/sh\nwhile [ $# -gt 0 ]; do [ \"$1\" = --out ] && out=\"$2\"; shift; done\n\
                 echo \"$(basename \"$out\")\" >> {calls}\n\
                 if [ \"$(basename \"$out\")\" = a ]; then\n\
                 printf '%s' '{lock}' > {dir}/b/sweep.lock\n\
                 echo '{{}}' > {dir}/c/report.json\nfi\n",
                calls = calls.display(),
                lock = other_lock,
                dir = plan.dir.display(),
            ),
        )
        .unwrap();
        std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
        let summary = run_local(&plan, &Binary::new(&exe), 1, &mut Silent).unwrap();
        other.kill().unwrap();
        let _ = other.wait();
        assert_eq!(std::fs::read_to_string(&calls).unwrap(), "a\n");
        assert_eq!(summary.finished, ["a"]);
        assert_eq!(summary.running_elsewhere, ["b"]);
        assert_eq!(summary.kept, ["c"]);
        assert!(summary.failed.is_empty(), "{:?}", summary.failed);
        // The finished run's lock is gone; the other process's is left as it was.
        assert!(!lock_file(&plan, &plan.cells[0]).exists());
        assert_eq!(std::fs::read_to_string(lock_file(&plan, &plan.cells[1])).unwrap(), other_lock);
        let _ = std::fs::remove_dir_all(&plan.dir);
    }

    #[test]
    fn a_stale_lock_is_taken_over_and_a_live_one_is_not() {
        let plan = plan("stale", &["a"]);
        let cell = &plan.cells[0];
        let mut gone = Command::new("true").spawn().unwrap();
        gone.wait().unwrap();
        std::fs::write(lock_file(&plan, cell), lock_text(gone.id())).unwrap();
        assert_eq!(claim(&plan, cell).unwrap(), Claim::Taken);
        assert_eq!(
            std::fs::read_to_string(lock_file(&plan, cell)).unwrap(),
            lock_text(std::process::id())
        );
        // This process is alive, so a second claim finds the cell held.
        assert_eq!(claim(&plan, cell).unwrap(), Claim::Elsewhere);
        // No temporary lock is left beside it.
        let names: Vec<String> = std::fs::read_dir(plan.dir.join("a"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["sweep.lock"]);
        std::fs::write(plan.folder(cell).report_json(), "{}").unwrap();
        assert_eq!(claim(&plan, cell).unwrap(), Claim::Finished);
        let _ = std::fs::remove_dir_all(&plan.dir);
    }

    /// Two sweeps that find one stale lock: the second decides only after the first has
    /// replaced it, so it finds the cell held. Here the first is this test holding the claim
    /// mutex while it writes a live lock over the stale one (what the other sweep's claim
    /// does); a claim that did not wait would take the cell on the stale lock it read.
    #[test]
    fn a_claim_waits_for_another_claim_on_the_same_stale_lock() {
        let plan = plan("claim-race", &["a"]);
        let cell = plan.cells[0].clone();
        let mut gone = Command::new("true").spawn().unwrap();
        gone.wait().unwrap();
        std::fs::write(lock_file(&plan, &cell), lock_text(gone.id())).unwrap();
        let held = claim_mutex(&plan).unwrap();
        let second = {
            let (plan, cell) = (plan.clone(), cell.clone());
            std::thread::spawn(move || claim(&plan, &cell).unwrap())
        };
        std::thread::sleep(Duration::from_millis(300));
        assert!(!second.is_finished(), "the claim went on while another held the mutex");
        // The first claim's outcome: the stale lock replaced by a live process's.
        std::fs::write(lock_file(&plan, &cell), lock_text(std::process::id())).unwrap();
        drop(held);
        assert_eq!(second.join().unwrap(), Claim::Elsewhere);
        assert_eq!(
            std::fs::read_to_string(lock_file(&plan, &cell)).unwrap(),
            lock_text(std::process::id())
        );
        let _ = std::fs::remove_dir_all(&plan.dir);
    }

    /// A filesystem without locks lets claims go on (as before the mutex); any other failure
    /// of the lock is reported.
    #[test]
    fn only_a_filesystem_without_locks_lets_claims_go_on_without_the_mutex() {
        for errno in [libc::ENOLCK, libc::EOPNOTSUPP, libc::ENOSYS] {
            assert!(no_locks_here(&std::io::Error::from_raw_os_error(errno)), "{errno}");
        }
        for errno in [libc::EACCES, libc::EIO, libc::EBADF] {
            assert!(!no_locks_here(&std::io::Error::from_raw_os_error(errno)), "{errno}");
        }
    }

    /// A Slurm task's lock on a compute node is not taken over by a sweep on the login node:
    /// both would write one folder.
    #[test]
    fn a_lock_written_on_another_machine_is_left_to_it() {
        let plan = plan("remote", &["a"]);
        let cell = &plan.cells[0];
        let remote = "a-compute-node-of-another-name 4711 slurm:99_0";
        std::fs::write(lock_file(&plan, cell), remote).unwrap();
        assert_eq!(cell_state(&plan, cell), CellState::RunningOn);
        assert_eq!(claim(&plan, cell).unwrap(), Claim::Elsewhere);
        assert_eq!(std::fs::read_to_string(lock_file(&plan, cell)).unwrap(), remote);
        let _ = std::fs::remove_dir_all(&plan.dir);
    }
}
