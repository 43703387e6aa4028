//! `emo-train sweep`: a grid of pipeline runs, `--jobs N` at a time here, or as a Slurm job
//! array (`--slurm`, `--submit`); `--cell NAME` is what each array task runs.

use std::io::IsTerminal;
use std::path::PathBuf;

use emo_train::sweep::local::{SweepObserver, SweepSummary};
use emo_train::sweep::slurm::{self, SlurmOptions};
use emo_train::sweep::{self, Cell, Plan};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use super::CliError;

/// `emo-train sweep`'s arguments.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// The grid (TOML: datasets, methods, seeds, config, overrides). Without it the plan
    /// already in --out is run (a sweep started again).
    #[arg(long)]
    grid: Option<PathBuf>,
    /// The sweep's folder: sweep.json, and one pipeline run folder per cell.
    #[arg(long)]
    out: PathBuf,
    /// Runs at a time on this machine (default: the cores); with --slurm, the most array
    /// tasks running at once (default: no limit). At least 1.
    #[arg(long)]
    jobs: Option<std::num::NonZeroUsize>,
    /// Write a Slurm job array (DIR/slurm/sweep.sbatch) instead of running here.
    #[arg(long)]
    slurm: bool,
    /// With --slurm: submit it with sbatch.
    #[arg(long, requires = "slurm")]
    submit: bool,
    #[command(flatten)]
    slurm_options: SlurmOptions,
    /// Run the cell of this name in --out's plan and exit (what each Slurm array task runs);
    /// a number that names no cell is the cell's index in the plan.
    #[arg(long, value_name = "NAME", conflicts_with_all = ["grid", "slurm"])]
    cell: Option<String>,
    /// Print each cell's state (finished, running, unfinished, with where it is) and exit;
    /// writes nothing (with --grid: that grid's cells in --out, the folder left as it is).
    #[arg(long, conflicts_with_all = ["slurm", "cell"])]
    status: bool,
    /// Only the cells whose names contain TEXT (repeatable: any of them), here or in
    /// --status; the others are left as they are. For part of a grid, such as the cells of
    /// the datasets already collected, or one seed: `--only seed-3`.
    #[arg(long, value_name = "TEXT", conflicts_with_all = ["slurm", "cell"])]
    only: Vec<String>,
    /// No progress view: one line per cell as it ends.
    #[arg(long)]
    quiet: bool,
}

/// `--status`: one line per cell.
fn status(plan: &Plan) {
    let mut counts = [0usize; 3];
    for cell in &plan.cells {
        let folder = plan.folder(cell);
        let (i, state, result) = match sweep::cell_state(plan, cell) {
            // A finished cell by its report (the score every table gives).
            sweep::CellState::Finished => {
                (0, "finished".to_string(), sweep::local::result_of(&folder.report_json()))
            }
            sweep::CellState::Running(pid) => (1, format!("running (process {pid})"), None),
            sweep::CellState::RunningOn => {
                let lock = std::fs::read_to_string(sweep::lock_file(plan, cell));
                let holder = lock.unwrap_or_default().trim().to_string();
                (1, format!("running on {holder}"), None)
            }
            sweep::CellState::Unfinished => (2, "unfinished".to_string(), None),
        };
        counts[i] += 1;
        let at = result.unwrap_or_else(|| sweep::local::where_it_is(&folder.metrics()));
        println!("{:60} {state:24} {at}", cell.name);
    }
    println!("{} finished, {} running, {} unfinished", counts[0], counts[1], counts[2]);
}

/// The console's view of a sweep: a bar for the whole sweep and a line per running cell.
struct Progress {
    multi: Option<MultiProgress>,
    total: Option<ProgressBar>,
    lines: Vec<(String, ProgressBar)>,
}

impl Progress {
    fn new(quiet: bool) -> Progress {
        let multi = (!quiet && std::io::stderr().is_terminal()).then(MultiProgress::new);
        Progress { multi, total: None, lines: Vec::new() }
    }

    fn say(&self, text: &str) {
        match &self.multi {
            Some(m) => {
                let _ = m.println(text);
            }
            None => println!("{text}"),
        }
    }
}

impl SweepObserver for Progress {
    fn start(&mut self, total: usize, done: usize) {
        self.say(&format!("sweep: {total} runs, {done} finished earlier"));
        if let Some(m) = &self.multi {
            let bar = m.add(ProgressBar::new(total as u64));
            bar.set_style(
                ProgressStyle::with_template("sweep [{bar:40}] {pos}/{len} runs {elapsed_precise}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_position(done as u64);
            self.total = Some(bar);
        }
    }

    fn started(&mut self, cell: &Cell) {
        if let Some(m) = &self.multi {
            let line = m.add(ProgressBar::new_spinner());
            line.set_message(format!("{}: starting", cell.name));
            self.lines.push((cell.name.clone(), line));
        }
    }

    fn progress(&mut self, cell: &Cell, where_it_is: &str) {
        if let Some((_, line)) = self.lines.iter().find(|(n, _)| *n == cell.name) {
            line.set_message(format!("{}: {where_it_is}", cell.name));
            line.tick();
        }
    }

    fn ended(&mut self, cell: &Cell, error: Option<&str>) {
        if let Some(i) = self.lines.iter().position(|(n, _)| *n == cell.name) {
            let (_, line) = self.lines.swap_remove(i);
            line.finish_and_clear();
        }
        if let Some(t) = &self.total {
            t.inc(1);
        }
        match error {
            None => self.say(&format!("{}: finished", cell.name)),
            Some(e) => self.say(&format!("{}: FAILED: {e}", cell.name)),
        }
    }
}

fn report(summary: &SweepSummary, plan: &Plan) -> Result<(), CliError> {
    println!(
        "sweep: {} finished now, {} kept, {} running elsewhere, {} failed, in {:.1} s; `emo-train table {}` tables it",
        summary.finished.len(),
        summary.kept.len(),
        summary.running_elsewhere.len(),
        summary.failed.len(),
        summary.seconds,
        plan.dir.display()
    );
    if summary.failed.is_empty() {
        return Ok(());
    }
    let names: Vec<&str> = summary.failed.iter().map(|(n, _)| n.as_str()).collect();
    Err(format!("{} runs failed: {} (each one's log.txt says why)", names.len(), names.join(", "))
        .into())
}

/// The binary the cells of a sweep run here: this process's own, through `/proc/self/exe`
/// where there is one, shown under the name this sweep was started by. An `emo-train`
/// rebuilt or removed while the sweep runs (its path then names another file, or none)
/// leaves every cell on the binary the sweep started with, which is also what a resumed
/// cell's checkpoint was written by; `exe` elsewhere.
fn running_binary(exe: PathBuf) -> sweep::Binary {
    let own = PathBuf::from("/proc/self/exe");
    if !own.exists() {
        return sweep::Binary::new(exe);
    }
    let shown_as = std::env::args_os().next().unwrap_or_else(|| exe.into_os_string());
    sweep::Binary { file: own, shown_as }
}

/// Runs `emo-train sweep`.
pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    let exe = std::env::current_exe()?;
    let plan = match &args.grid {
        Some(g) => {
            let expanded = sweep::expand(&sweep::read_grid(g)?, g, &args.out)?;
            // --status only looks: the grid's cells as they stand, nothing planned or written.
            if !args.status {
                sweep::save_plan(&expanded)?;
            }
            expanded.plan
        }
        None => Plan::load(&args.out)?,
    };
    // What runs or is shown; `sweep.json` above keeps every cell of the grid.
    let plan = plan.only(&args.only)?;
    if args.status {
        status(&plan);
        return Ok(());
    }
    if let Some(k) = &args.cell {
        return match sweep::run_cell(&plan, k, &running_binary(exe))? {
            true => Ok(()),
            false => Err(format!("cell {k} did not finish").into()),
        };
    }
    if args.slurm {
        let Some(script) =
            slurm::write_job(&plan, &exe, &args.slurm_options, args.jobs.map(|j| j.get()))?
        else {
            println!(
                "every cell of {} is finished or running: nothing to submit",
                plan.dir.display()
            );
            return Ok(());
        };
        println!("wrote {}", script.display());
        if args.submit {
            let id = slurm::submit(&script)?;
            println!("submitted job array {id}; logs in {}", plan.dir.join("slurm/logs").display());
        } else {
            println!("submit it with: sbatch {}", script.display());
        }
        return Ok(());
    }
    let jobs =
        args.jobs.or_else(|| std::thread::available_parallelism().ok()).map_or(1, |n| n.get());
    sweep::check_inputs(&plan)?;
    let mut progress = Progress::new(args.quiet);
    let summary = sweep::run_local(&plan, &running_binary(exe), jobs, &mut progress)?;
    drop(progress);
    report(&summary, &plan)
}
