//! A sweep as a Slurm job array: one array task per unfinished cell, each running
//! `emo-train sweep --out DIR --cell NAME`, which runs that cell's `pipeline --resume`. The
//! script maps each task's index to its cell's name: a grid grown into the folder while the
//! array waits re-plans the cells in a new order, and an index would then name another cell. A task
//! that is preempted or requeued (`--requeue`) starts again and continues from the cell's
//! checkpoints. Its output goes to `slurm/logs/NAME.log` (NAME the cell's), appended to, not
//! replaced; Slurm's own messages about the task (a time limit's cancellation) go to
//! `slurm/logs/task-JOB_K.log`, one file per submission and index, so a grid re-submitted after
//! it grew never writes two cells into one file.
//!
//! Slurm is the scheduler; nothing here schedules. `write_job` writes the batch script,
//! `submit` hands it to `sbatch`.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::{cell_state, CellState, Plan, SweepError};
use crate::output::{create_parent, write_atomic};

/// The resources of each task (the `sbatch` options of the same names).
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct SlurmOptions {
    /// Wall-clock limit of each task (`--time`).
    #[arg(long = "slurm-time", default_value = "24:00:00")]
    pub time: String,
    /// Memory of each task (`--mem`).
    #[arg(long = "slurm-mem", default_value = "8G")]
    pub mem: String,
    /// CPUs of each task (`--cpus-per-task`); a run uses the config's `threads`.
    #[arg(long = "slurm-cpus", default_value_t = 1)]
    pub cpus: usize,
    /// The partition (`--partition`), else the cluster's default.
    #[arg(long = "slurm-partition")]
    pub partition: Option<String>,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        SlurmOptions { time: "24:00:00".into(), mem: "8G".into(), cpus: 1, partition: None }
    }
}

/// The batch script of the sweep, `DIR/slurm/sweep.sbatch`.
pub fn script_file(plan: &Plan) -> PathBuf {
    plan.dir.join("slurm").join("sweep.sbatch")
}

/// The plan indices of the cells nobody has finished or holds.
fn unfinished(plan: &Plan) -> Vec<usize> {
    (0..plan.cells.len())
        .filter(|&i| cell_state(plan, &plan.cells[i]) == CellState::Unfinished)
        .collect()
}

/// The `--array` indices of the unfinished cells, `0,2-5`-style, with `%max` when `max` is set;
/// `None` when every cell is finished or running.
pub fn array_spec(plan: &Plan, max: Option<usize>) -> Option<String> {
    spec_of(&unfinished(plan), max)
}

/// [`array_spec`] of the cell indices `todo` (ascending).
fn spec_of(todo: &[usize], max: Option<usize>) -> Option<String> {
    if todo.is_empty() {
        return None;
    }
    let mut parts = Vec::new();
    let mut i = 0;
    while i < todo.len() {
        let mut j = i;
        while j + 1 < todo.len() && todo[j + 1] == todo[j] + 1 {
            j += 1;
        }
        parts.push(if i == j { todo[i].to_string() } else { format!("{}-{}", todo[i], todo[j]) });
        i = j + 1;
    }
    let mut spec = parts.join(",");
    if let Some(m) = max {
        spec.push_str(&format!("%{m}"));
    }
    Some(spec)
}

/// Quotes `s` for a POSIX shell.
fn quoted(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Writes the batch script of `plan`'s unfinished cells (at most `max_running` at once),
/// running `exe`; returns its path, or `None` when nothing is left to run.
pub fn write_job(
    plan: &Plan,
    exe: &Path,
    opts: &SlurmOptions,
    max_running: Option<usize>,
) -> Result<Option<PathBuf>, SweepError> {
    // `#SBATCH` lines are not read by a shell: a space there ends the option's value, and
    // `%` in --output is one of Slurm's file-name patterns.
    let dir_text = plan.dir.to_string_lossy();
    if let Some(c) = dir_text.chars().find(|c| c.is_whitespace() || *c == '%') {
        return Err(SweepError::SlurmFolder {
            dir: plan.dir.clone(),
            reason: format!("its path holds {c:?}, which an #SBATCH line cannot hold"),
        });
    }
    let todo = unfinished(plan);
    let Some(array) = spec_of(&todo, max_running) else { return Ok(None) };
    let logs = plan.dir.join("slurm").join("logs");
    std::fs::create_dir_all(&logs)
        .map_err(|source| crate::output::WriteError { path: logs.clone(), source })?;
    let dir = plan.dir.to_string_lossy();
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "# emo-train sweep of {} cells in {dir}: one array task per unfinished cell.\n",
        plan.cells.len()
    ));
    s.push_str("#SBATCH --job-name=emo-sweep\n");
    s.push_str(&format!("#SBATCH --array={array}\n"));
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", opts.cpus));
    s.push_str(&format!("#SBATCH --mem={}\n", opts.mem));
    s.push_str(&format!("#SBATCH --time={}\n", opts.time));
    if let Some(p) = &opts.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    s.push_str("#SBATCH --requeue\n#SBATCH --open-mode=append\n");
    s.push_str(&format!("#SBATCH --output={}/task-%A_%a.log\n", logs.to_string_lossy()));
    s.push_str(&format!("#SBATCH --chdir={dir}\n"));
    s.push_str("set -euo pipefail\n");
    s.push_str(
        "# Each task's cell by name: a grid grown into the folder re-plans the cells' order.\n",
    );
    s.push_str("cells=(\n");
    for &i in &todo {
        s.push_str(&format!("  [{i}]={}\n", quoted(&plan.cells[i].name)));
    }
    s.push_str(")\n");
    s.push_str("cell=\"${cells[$SLURM_ARRAY_TASK_ID]}\"\n");
    s.push_str(
        "# The cell's output in a log named by it (Slurm's own messages stay in --output).\n",
    );
    s.push_str(&format!("exec >>{}/\"$cell.log\" 2>&1\n", quoted(&logs.to_string_lossy())));
    s.push_str(&format!(
        "exec {} sweep --out {} --cell=\"$cell\"\n",
        quoted(&exe.to_string_lossy()),
        quoted(&dir)
    ));
    let path = script_file(plan);
    create_parent(&path)?;
    write_atomic(&path, s.as_bytes())?;
    Ok(Some(path))
}

/// Submits `script` with `sbatch --parsable`; returns the job id.
pub fn submit(script: &Path) -> Result<String, SweepError> {
    let out = Command::new("sbatch").arg("--parsable").arg(script).output().map_err(|e| {
        SweepError::Slurm(format!("cannot run sbatch ({e}): is Slurm installed here?"))
    })?;
    if !out.status.success() {
        return Err(SweepError::Slurm(String::from_utf8_lossy(&out.stderr).trim().to_string()));
    }
    let id =
        String::from_utf8_lossy(&out.stdout).trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() {
        return Err(SweepError::Slurm("printed no job id".into()));
    }
    Ok(id)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::Method;
    use crate::sweep::Cell;

    #[test]
    fn the_array_lists_only_unfinished_cells_as_ranges() {
        let dir = std::env::temp_dir().join(format!("emo-array-spec-{}", std::process::id()));
        let cells: Vec<Cell> = (0..7)
            .map(|i| Cell {
                name: format!("c{i}"),
                dataset: "d.hdf5".into(),
                env: "Pendulum-v1".into(),
                method: Method::Emo,
                seed: i,
                overrides: vec![],
            })
            .collect();
        let plan = Plan { dir: dir.clone(), preset: None, cells };
        assert_eq!(array_spec(&plan, None).as_deref(), Some("0-6"));
        for i in [1, 6] {
            std::fs::create_dir_all(dir.join(format!("c{i}"))).unwrap();
            std::fs::write(dir.join(format!("c{i}/report.json")), "{}").unwrap();
        }
        assert_eq!(array_spec(&plan, Some(3)).as_deref(), Some("0,2-5%3"));
        for i in [0, 2, 3, 4, 5] {
            std::fs::create_dir_all(dir.join(format!("c{i}"))).unwrap();
            std::fs::write(dir.join(format!("c{i}/report.json")), "{}").unwrap();
        }
        assert_eq!(array_spec(&plan, None), None, "nothing left to run");
        assert_eq!(quoted("it's"), r"'it'\''s'");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `#SBATCH --output=` and `--chdir=` are not read by a shell: a folder with a space or a
    /// `%` is refused, naming it, before anything is written.
    #[test]
    fn a_folder_an_sbatch_line_cannot_hold_is_refused() {
        let cell = Cell {
            name: "c".into(),
            dataset: "d.hdf5".into(),
            env: "Pendulum-v1".into(),
            method: Method::Emo,
            seed: 1,
            overrides: vec![],
        };
        let base = std::env::temp_dir().join(format!("emo-slurm-folder-{}", std::process::id()));
        for (name, bad) in [("my sweep", "' '"), ("run%j", "'%'"), ("tab\there", "'\\t'")] {
            let plan = Plan { dir: base.join(name), preset: None, cells: vec![cell.clone()] };
            let e = write_job(&plan, Path::new("emo-train"), &SlurmOptions::default(), None)
                .unwrap_err()
                .to_string();
            assert!(e.contains(name) && e.contains(bad) && e.contains("another --out"), "{e}");
            assert!(!plan.dir.exists(), "{e}");
        }
    }
}
