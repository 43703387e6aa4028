//! Sweeps: the paper's grid of datasets x methods x seeds x config overrides as one command,
//! run `--jobs N` at a time on this machine ([`run_local`]) or as a Slurm job array
//! ([`slurm`]), each cell an ordinary `pipeline` run folder; [`table`] reads them back as the
//! paper's table 1.
//!
//! Every cell runs `emo-train pipeline ... --resume` in its own process: a killed sweep
//! started again continues its unfinished cells where their checkpoints are and keeps the
//! finished ones, a requeued Slurm task does the same, and a resume's identity checks (dataset,
//! config, model) apply to every cell. A cell is finished when its `report.json` is written; it
//! is running while its lock file names a live process. A sweep takes a cell's lock just before
//! it starts the cell (not when it plans its queue), so two sweeps of one grid, or a sweep and
//! a Slurm task, share its cells and never run one twice at once.

pub mod grid;
pub mod local;
pub mod slurm;
pub mod table;

use std::path::{Path, PathBuf};

pub use grid::{expand, read_grid, Cell, Expanded, Grid, Plan};
pub use local::{run_cell, run_local, Binary, SweepSummary};

/// What a sweep can fail on.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The grid file cannot be read, does not parse, or expands to nothing runnable.
    #[error("grid {path}: {reason}")]
    Grid { path: PathBuf, reason: String },
    /// A sweep's file cannot be read.
    #[error("cannot read {path}: {reason}")]
    Read { path: PathBuf, reason: String },
    /// A file cannot be written.
    #[error(transparent)]
    Write(#[from] crate::output::WriteError),
    /// The sweep's folder holds a plan of another grid.
    #[error("{path} is the plan of another sweep: {what}; use a new --out folder, or remove sweep.json to adopt its runs")]
    OtherPlan { path: PathBuf, what: String },
    /// A planned cell's config is no longer what the grid gives it.
    #[error("cell {cell}: the grid now gives it another config than {file}, the one it was planned with (has the grid's config file changed?); resume the sweep as planned with `emo-train sweep --out {dir}` (no --grid), or plan the new grid in a new --out folder")]
    ConfigChanged { cell: String, file: PathBuf, dir: PathBuf },
    /// `--cell` names no cell of the plan, by name or by index.
    #[error("cell {cell}: no cell of the plan in {dir} has that name or index (it has {cells} cells; their names: emo-train sweep --out {dir} --status)")]
    NoCell { cell: String, dir: PathBuf, cells: usize },
    /// `--only` matches no cell of the plan.
    #[error("--only {only:?}: no cell of the plan in {dir} has a name containing it (the names: emo-train sweep --out {dir} --status)")]
    NoMatch { only: Vec<String>, dir: PathBuf },
    /// Cells still to run whose datasets cannot be read.
    #[error("the sweep cannot start: {problems}; {blocked} of the {to_run} cells still to run read these files: make them, or run the others on their own with --only (a part of their names; `emo-train sweep --out {dir} --status` lists them)")]
    Inputs { problems: String, blocked: usize, to_run: usize, dir: PathBuf },
    /// A run cannot be started.
    #[error("cannot start {what}: {reason}")]
    Spawn { what: String, reason: String },
    /// Slurm refused the job.
    #[error("sbatch: {0}")]
    Slurm(String),
    /// The sweep's folder cannot be named in an `#SBATCH` line.
    #[error("{dir}: {reason}; a Slurm sweep needs a folder without them (use another --out)")]
    SlurmFolder { dir: PathBuf, reason: String },
}

/// Where a cell is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellState {
    /// Its `report.json` is written.
    Finished,
    /// A live process holds its lock.
    Running(u32),
    /// Its lock was written on another machine (a Slurm task on a node), whose process cannot
    /// be checked from here: it counts as running there, and is never taken over from here
    /// (removing the lock file is the way to release one whose task is gone).
    RunningOn,
    /// Not started, or stopped before it finished.
    Unfinished,
}

/// The lock file of a cell: the process id of the `pipeline` running it.
pub fn lock_file(plan: &Plan, cell: &Cell) -> PathBuf {
    plan.dir.join(&cell.name).join("sweep.lock")
}

/// What `/proc/PID/stat` says of a live process `pid` (Linux): `None` when there is none, or
/// only a zombie (a run killed while its sweep was killed too may wait unreaped where no init
/// process reaps orphans); otherwise when it started, as `start:BOOT_ID:TICKS` (the boot's id
/// and field 22, the start in clock ticks since boot), `None` inside when that cannot be read.
/// A PID and its start name one process, where a PID alone may be another's after a reboot or
/// a wrap-around. One read of the file answers both.
fn live_process(pid: u32) -> Option<Option<String>> {
    let stat = std::fs::read_to_string(Path::new(&format!("/proc/{pid}/stat"))).ok()?;
    // `pid (comm) S ...`: after the command's closing bracket come fields 3 (the state) onwards.
    let mut fields = stat.rsplit_once(')')?.1.split_whitespace();
    if matches!(fields.next().and_then(|state| state.chars().next()), Some('Z' | 'X') | None) {
        return None;
    }
    let ticks = fields.nth(22 - 4);
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").ok();
    Some(ticks.zip(boot).map(|(ticks, boot)| format!("start:{}:{ticks}", boot.trim())))
}

/// When process `pid` started (see [`live_process`]), while it lives.
fn started(pid: u32) -> Option<String> {
    live_process(pid).flatten()
}

/// This machine's name, as the lock files record it.
fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

/// The Slurm array task this process runs as (`slurm:JOB_TASK`), if it is one.
fn slurm_task() -> Option<String> {
    let job = std::env::var("SLURM_ARRAY_JOB_ID").ok()?;
    let task = std::env::var("SLURM_ARRAY_TASK_ID").ok()?;
    Some(format!("slurm:{job}_{task}"))
}

/// The text of a lock held by process `pid` on this machine: `HOST PID`, then when the process
/// started (where `/proc` says) and the Slurm task (where this process is one).
fn lock_text(pid: u32) -> String {
    let tags: Vec<String> = [started(pid), slurm_task()].into_iter().flatten().collect();
    std::iter::once(format!("{} {pid}", host())).chain(tags).collect::<Vec<_>>().join(" ")
}

/// Whether `lock` was written for process `pid` of this machine (whatever its tags say).
pub(crate) fn holds(lock: &str, pid: u32) -> bool {
    let mut fields = lock.split_whitespace();
    fields.next() == Some(host().as_str()) && fields.next() == Some(pid.to_string().as_str())
}

/// Where `cell` of `plan` is. A lock written here counts while its process lives. A lock
/// written on another machine counts as running there ([`CellState::RunningOn`]: a sweep on a
/// login node must not take the cells of a Slurm array running on the compute nodes), except
/// for this very Slurm task's own lock (a task requeued onto another node: Slurm runs each task
/// once at a time).
pub fn cell_state(plan: &Plan, cell: &Cell) -> CellState {
    if plan.folder(cell).report_json().exists() {
        return CellState::Finished;
    }
    let lock = std::fs::read_to_string(lock_file(plan, cell)).unwrap_or_default();
    lock_state(&lock, &host(), slurm_task().as_deref())
}

/// What a lock's text says, read on machine `here` by a process that is Slurm task `task`.
fn lock_state(lock: &str, here: &str, task: Option<&str>) -> CellState {
    let fields: Vec<&str> = lock.split_whitespace().collect();
    let tag = |prefix: &str| fields.iter().skip(2).find(|f| f.starts_with(prefix)).copied();
    match fields[..] {
        // A live process of that PID, and (where the lock says when it started) that very
        // process: one that took the PID over later does not hold the cell.
        [h, pid, ..] if h == here => match pid.parse() {
            Ok(pid) => match live_process(pid) {
                Some(start) if tag("start:").is_none_or(|s| start.as_deref() == Some(s)) => {
                    CellState::Running(pid)
                }
                _ => CellState::Unfinished,
            },
            Err(_) => CellState::Unfinished,
        },
        [_, _, ..] if task.is_some() && tag("slurm:") == task => CellState::Unfinished,
        [_, _, ..] => CellState::RunningOn,
        // No lock, or one cut or emptied: nothing holds the cell.
        _ => CellState::Unfinished,
    }
}

/// Checks that every cell still to run can start here: its dataset is a file this process can
/// open. A sweep runs for hours; a missing or misspelt file is refused before the first cell
/// starts, each such file named, with how many of the cells still to run read them, rather
/// than when its turn comes. (Not part of [`expand`]: a Slurm job is written where its data
/// need not be.)
pub fn check_inputs(plan: &Plan) -> Result<(), SweepError> {
    // Each dataset opened once; its error kept for every cell that reads it.
    let mut opened: std::collections::BTreeMap<&Path, Option<String>> = Default::default();
    let (mut to_run, mut blocked) = (0, 0);
    for cell in &plan.cells {
        if cell_state(plan, cell) == CellState::Finished {
            continue;
        }
        to_run += 1;
        let problem = opened.entry(&cell.dataset).or_insert_with(|| {
            std::fs::File::open(&cell.dataset)
                .err()
                .map(|e| format!("{}: {e}", cell.dataset.display()))
        });
        blocked += usize::from(problem.is_some());
    }
    let problems: Vec<String> = opened.into_values().flatten().collect();
    match problems.is_empty() {
        true => Ok(()),
        false => Err(SweepError::Inputs {
            problems: problems.join("; "),
            blocked,
            to_run,
            dir: plan.dir.clone(),
        }),
    }
}

/// Writes an expanded grid into its sweep's folder: each cell's `grid.toml`, then the plan as
/// `sweep.json`, refusing, before anything is written, a folder that holds another grid's plan
/// (a grid may grow: cells already planned must stay as they were, their configs too). A
/// cell's config that differs from the `grid.toml` it was planned with (the grid's config file
/// edited since) is refused: rewritten, it would no longer say what the cell's finished stages
/// ran with, and a stopped cell would be refused on resume by its own checkpoint.
pub fn save_plan(expanded: &Expanded) -> Result<(), SweepError> {
    let plan = &expanded.plan;
    let path = grid::plan_file(&plan.dir);
    if path.exists() {
        let old = Plan::load(&plan.dir)?;
        let other = |what: String| SweepError::OtherPlan { path: path.clone(), what };
        for cell in &old.cells {
            match plan.cells.iter().find(|c| c.name == cell.name) {
                Some(now) if now == cell => {}
                Some(_) => return Err(other(format!("cell {} is planned differently", cell.name))),
                None => return Err(other(format!("cell {} is not in this grid", cell.name))),
            }
        }
        if old.preset != plan.preset {
            return Err(other(format!("preset {:?}, now {:?}", old.preset, plan.preset)));
        }
        for (cell, text) in plan.cells.iter().zip(&expanded.configs) {
            let file = plan.config_file(cell);
            match std::fs::read_to_string(&file) {
                Ok(planned) if planned != *text => {
                    return Err(SweepError::ConfigChanged {
                        cell: cell.name.clone(),
                        file,
                        dir: plan.dir.clone(),
                    })
                }
                _ => {}
            }
        }
    }
    for (cell, text) in plan.cells.iter().zip(&expanded.configs) {
        let file = plan.config_file(cell);
        crate::output::create_parent(&file)?;
        crate::output::write_atomic(&file, text.as_bytes())?;
    }
    crate::output::write_json(&path, plan)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_from_another_machine_counts_as_running_there_unless_it_is_this_slurm_task() {
        let me = std::process::id();
        // Written here: the process decides.
        assert_eq!(lock_state(&format!("here {me}"), "here", None), CellState::Running(me));
        assert_eq!(
            lock_state(&format!("here {me} slurm:7_3"), "here", None),
            CellState::Running(me)
        );
        assert_eq!(lock_state("here 4294967295", "here", None), CellState::Unfinished);
        // Written on a node: its process cannot be checked from here, so it is running there
        // (a login node's sweep must not take a running array's cells), with or without Slurm.
        assert_eq!(lock_state("node12 4711", "here", None), CellState::RunningOn);
        assert_eq!(lock_state("node12 4711 slurm:7_3", "here", None), CellState::RunningOn);
        assert_eq!(
            lock_state("node12 4711 slurm:7_3", "here", Some("slurm:7_4")),
            CellState::RunningOn
        );
        // The same Slurm task requeued onto another node: its own old lock.
        assert_eq!(
            lock_state("node12 4711 slurm:7_3", "here", Some("slurm:7_3")),
            CellState::Unfinished
        );
        // A lock that records when its process started is that process's only: the PID taken
        // over by another process (after a reboot, or a wrap-around) holds nothing.
        let mine = started(me).unwrap();
        assert_eq!(lock_state(&format!("here {me} {mine}"), "here", None), CellState::Running(me));
        let reused = format!("here {me} start:another-boot:1");
        assert_eq!(lock_state(&reused, "here", None), CellState::Unfinished);
        assert!(lock_text(me).contains(&mine));
        // No lock, or a cut one.
        assert_eq!(lock_state("", "here", None), CellState::Unfinished);
        assert_eq!(lock_state("node12", "here", None), CellState::Unfinished);
    }
}
