//! A sweep's grid and the plan it expands to.
//!
//! The grid (TOML) names datasets, methods, seeds and config overrides; the plan is their
//! product, one [`Cell`] per combination, each a `pipeline` run folder in the sweep's folder
//! whose name says what it is (`halfcheetah-medium_mopo_mdp.lambda=2.5_seed-1`). The plan is
//! saved as `sweep.json`, with absolute paths, so a Slurm task, a resumed sweep and
//! `emo-train table` read the same cells whatever their working directory.
//!
//! ```toml
//! methods = ["emo", "mopo"]
//! seeds = [1, 2, 3]
//! config = "docs/runs/real.toml"     # optional: layered over each dataset's preset
//!
//! [[datasets]]
//! path = "runs/data/halfcheetah-medium-s2.hdf5"
//! env = "HalfCheetah-v4"
//!
//! [overrides]                        # optional: dotted config keys, one list each
//! "mdp.lambda" = [1.0, 2.5, 5.0]
//!
//! [[cases]]                          # optional: settings that go together, one cell set each
//!                                    # (keys dotted and quoted, as in [overrides])
//! "policy.bc_weight" = 0.0
//! [[cases]]
//! "policy.bc_weight" = 2.5
//! "policy.bc_best_episodes" = 0.25
//! ```
//!
//! Cases are for settings that only mean something together (an ablation's rows, a value that
//! needs another set): the product of their keys' values would hold cells that are the same
//! run, or that the config refuses.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::SweepError;
use crate::config::ConfigChoice;
use crate::files::RunFolder;
use crate::pipeline::Method;

/// The grid file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// The datasets, each with the environment its policies are evaluated in.
    pub datasets: Vec<GridDataset>,
    /// The methods (`pipeline --method`).
    pub methods: Vec<Method>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// A config file layered over each dataset's preset (relative to the working directory).
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// A preset for every dataset instead of the one its file name selects.
    #[serde(default)]
    pub preset: Option<String>,
    /// Dotted config keys (`"mdp.lambda"`), each with the values to sweep.
    #[serde(default)]
    pub overrides: BTreeMap<String, Vec<toml::Value>>,
    /// Sets of dotted config keys with one value each, taken one at a time (with every
    /// combination of `overrides`); none: the overrides alone.
    #[serde(default)]
    pub cases: Vec<BTreeMap<String, toml::Value>>,
}

/// One dataset of the grid.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridDataset {
    /// The file.
    pub path: PathBuf,
    /// `pipeline --env`.
    pub env: String,
}

/// One run of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Its folder's name in the sweep's folder.
    pub name: String,
    /// The dataset (absolute).
    pub dataset: PathBuf,
    /// The environment.
    pub env: String,
    /// The method.
    pub method: Method,
    /// The seed.
    pub seed: u64,
    /// The overrides of this cell, key and value as TOML text, in the grid's key order.
    pub overrides: Vec<(String, String)>,
}

impl Cell {
    /// The dataset's name: its file stem.
    pub fn dataset_name(&self) -> String {
        self.dataset.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    }

    /// The column this cell is counted in: the method and its overrides.
    pub fn variant(&self) -> String {
        let mut v = self.method.name().to_string();
        for (k, val) in &self.overrides {
            v.push_str(&format!(" {k}={val}"));
        }
        v
    }
}

/// The expanded grid, as saved in `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The sweep's folder (absolute).
    pub dir: PathBuf,
    /// The preset every cell uses, where the grid names one.
    pub preset: Option<String>,
    /// The cells, in grid order: datasets, then methods, then overrides, then cases, then
    /// seeds.
    pub cells: Vec<Cell>,
}

/// `sweep.json` in a sweep's folder.
pub fn plan_file(dir: &Path) -> PathBuf {
    dir.join("sweep.json")
}

impl Plan {
    /// The run folder of `cell`.
    pub fn folder(&self, cell: &Cell) -> RunFolder {
        RunFolder::new(self.dir.join(&cell.name))
    }

    /// The config file `pipeline --config` gets for `cell`: the grid's config with the cell's
    /// overrides set.
    pub fn config_file(&self, cell: &Cell) -> PathBuf {
        self.dir.join(&cell.name).join("grid.toml")
    }

    /// The `emo-train` arguments that run `cell` (always `--resume`: a fresh folder starts,
    /// a killed run continues, a finished stage is kept).
    pub fn pipeline_args(&self, cell: &Cell) -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = vec!["pipeline".into(), "--dataset".into()];
        a.push(cell.dataset.clone().into());
        a.extend(["--env".into(), cell.env.clone().into(), "--method".into()]);
        a.push(cell.method.name().into());
        a.push("--config".into());
        a.push(self.config_file(cell).into());
        a.extend(["--seed".into(), cell.seed.to_string().into(), "--out".into()]);
        a.push(self.dir.join(&cell.name).into());
        if let Some(p) = &self.preset {
            a.extend(["--preset".into(), p.clone().into()]);
        }
        a.extend(["--resume".into(), "--quiet".into()]);
        a
    }

    /// The plan with only the cells whose names contain one of `only` (all of them when
    /// `only` is empty): a part of a grid run, or looked at, on its own, such as the cells
    /// of the datasets already collected. The sweep's own `sweep.json` keeps every cell.
    pub fn only(&self, only: &[String]) -> Result<Plan, SweepError> {
        if only.is_empty() {
            return Ok(self.clone());
        }
        let cells: Vec<Cell> = self
            .cells
            .iter()
            .filter(|c| only.iter().any(|o| c.name.contains(o.as_str())))
            .cloned()
            .collect();
        if cells.is_empty() {
            return Err(SweepError::NoMatch { only: only.to_vec(), dir: self.dir.clone() });
        }
        Ok(Plan { cells, ..self.clone() })
    }

    /// Reads `sweep.json` of the sweep in `dir`. The plan's folder is `dir` (made absolute),
    /// whatever folder the file was written in: a sweep moved or copied (`mv`, an rsync back
    /// from a cluster) is read, resumed and tabled where it now is, not at its old path, which
    /// may be gone or hold another copy's results.
    pub fn load(dir: &Path) -> Result<Plan, SweepError> {
        let path = plan_file(dir);
        let read = |reason: String| SweepError::Read { path: path.clone(), reason };
        let text = std::fs::read(&path).map_err(|e| read(e.to_string()))?;
        let mut plan: Plan = serde_json::from_slice(&text).map_err(|e| read(e.to_string()))?;
        plan.dir = std::path::absolute(dir).map_err(|e| read(e.to_string()))?;
        Ok(plan)
    }
}

/// Reads a grid file.
pub fn read_grid(path: &Path) -> Result<Grid, SweepError> {
    let bad = |reason: String| SweepError::Grid { path: path.into(), reason };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    toml::from_str(&text).map_err(|e| bad(e.to_string()))
}

/// The longest cell name: 255 bytes (a file name's limit) less the `.log` of its Slurm log.
const MAX_CELL_NAME: usize = 255 - ".log".len();

/// A TOML value as it is written in a file (strings quoted), and as a folder-name tag.
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        other => other.to_string(),
    }
}

fn tag(v: &toml::Value) -> String {
    let t = match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    t.chars()
        .map(|c| if c.is_ascii_alphanumeric() || "._-+".contains(c) { c } else { '-' })
        .collect()
}

/// Sets the dotted `key` of `table` to `value`, making the tables on the way.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts
        .pop()
        .filter(|l| !l.is_empty())
        .ok_or_else(|| format!("override {key:?}: an empty key"))?;
    let mut t = table;
    for p in parts {
        let entry =
            t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry.as_table_mut().ok_or_else(|| {
            format!("override {key:?}: {p:?} is a value in the config, not a table")
        })?;
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// A grid expanded: the plan, and the text of each cell's `grid.toml` in cell order. Nothing is
/// written until [`super::save_plan`] has checked the sweep's folder.
#[derive(Debug, Clone)]
pub struct Expanded {
    /// The plan.
    pub plan: Plan,
    /// What `pipeline --config` gets for each cell: the grid's config with its overrides.
    pub configs: Vec<String>,
}

/// Expands `grid` into the plan of a sweep in `dir` (made absolute) and checks each cell's
/// config resolves (an unknown key or a bad value is refused here, naming the cell, not hours
/// later in one run). Writes nothing: `sweep --status --grid` only looks, and a grid refused
/// by the folder's plan leaves the folder as it was.
pub fn expand(grid: &Grid, grid_path: &Path, dir: &Path) -> Result<Expanded, SweepError> {
    let bad = |reason: String| SweepError::Grid { path: grid_path.into(), reason };
    for (what, empty) in [
        ("datasets", grid.datasets.is_empty()),
        ("methods", grid.methods.is_empty()),
        ("seeds", grid.seeds.is_empty()),
    ] {
        if empty {
            return Err(bad(format!("`{what}` is empty: the grid has no cells")));
        }
    }
    if let Some((k, _)) = grid.overrides.iter().find(|(_, v)| v.is_empty()) {
        return Err(bad(format!("override {k:?} has no values")));
    }
    // Each cell's seed is one of `seeds`, passed to its run as --seed, which wins over any
    // `seed` in its config: an override or a case of it would name cells that run the same
    // config. One message for both, after where the seed was set.
    let seed_set =
        |at: &str| bad(format!("{at}: a cell's seed comes from `seeds` (list the seeds there)"));
    if grid.overrides.contains_key("seed") {
        return Err(seed_set("override \"seed\""));
    }
    // A table as a value replaces the config's whole table of that name: what an unquoted
    // dotted key (`policy.bc_weight = 2.5`) is in TOML, and it would drop every other key the
    // grid's config sets there while the config still resolves.
    let table_value = |what: String, k: &str| {
        bad(format!(
            "{what}: {k:?} is given a table: write each key dotted and in quotes \
             (\"policy.bc_weight\" = ...); unquoted, TOML reads it as a table, which would \
             replace the config's whole [{}] table",
            k.split('.').next().unwrap_or(k)
        ))
    };
    for (k, values) in &grid.overrides {
        if values.iter().any(toml::Value::is_table) {
            return Err(table_value("override".into(), k));
        }
    }
    // One key under another (`mdp` and `mdp.lambda`): the later one undoes the earlier.
    let nested = |a: &str, b: &str| {
        a == b || b.starts_with(&format!("{a}.")) || a.starts_with(&format!("{b}."))
    };
    for (i, case) in grid.cases.iter().enumerate() {
        let which = format!("case {} of {}", i + 1, grid.cases.len());
        if case.contains_key("seed") {
            return Err(seed_set(&format!("{which}: \"seed\"")));
        }
        if let Some((k, _)) = case.iter().find(|(_, v)| v.is_table()) {
            return Err(table_value(which, k));
        }
        let clash =
            case.keys().find_map(|k| grid.overrides.keys().find(|o| nested(k, o)).map(|o| (k, o)));
        if let Some((k, o)) = clash {
            let also = if k == o {
                "is also in [overrides]".to_string()
            } else {
                format!("and [overrides]' {o:?} set one key")
            };
            return Err(bad(format!(
                "{which}: {k:?} {also}: set it in one of them (in every case, for values that \
                 differ between cases)"
            )));
        }
    }
    let cwd = std::env::current_dir().map_err(|e| bad(e.to_string()))?;
    let absolute = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { cwd.join(p) };
    let dir = absolute(dir);
    let base: toml::Table = match &grid.config {
        Some(p) => {
            let text = std::fs::read_to_string(absolute(p)).map_err(|e| {
                bad(format!(
                    "config {}: {e} (a grid's paths are relative to the working directory, {})",
                    p.display(),
                    cwd.display()
                ))
            })?;
            text.parse().map_err(|e| bad(format!("config {}: {e}", p.display())))?
        }
        None => toml::Table::new(),
    };
    // Every combination of the overrides, in key order, the last key varying fastest.
    let mut combos: Vec<Vec<(&String, &toml::Value)>> = vec![Vec::new()];
    for (k, values) in &grid.overrides {
        combos = combos
            .iter()
            .flat_map(|c| values.iter().map(move |v| c.iter().copied().chain([(k, v)]).collect()))
            .collect();
    }
    // Then each case with each of them, in the cases' order (a case's keys in key order).
    if !grid.cases.is_empty() {
        combos = combos
            .iter()
            .flat_map(|c| {
                grid.cases.iter().map(move |case| c.iter().copied().chain(case).collect())
            })
            .collect();
    }
    let mut cells = Vec::new();
    let mut names = std::collections::HashSet::new();
    for d in &grid.datasets {
        if !emo_env::KNOWN_ENVS.contains(&d.env.as_str()) {
            return Err(bad(format!(
                "dataset {}: unknown environment {:?} (known: {})",
                d.path.display(),
                d.env,
                emo_env::KNOWN_ENVS.join(", ")
            )));
        }
        let dataset = absolute(&d.path);
        let stem =
            dataset.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        for &method in &grid.methods {
            for combo in &combos {
                for &seed in &grid.seeds {
                    let mut name = format!("{stem}_{}", method.name());
                    for (k, v) in combo {
                        name.push_str(&format!("_{k}={}", tag(v)));
                    }
                    name.push_str(&format!("_seed-{seed}"));
                    // The cell's folder is NAME and its Slurm log NAME.log: both must fit the
                    // 255-byte limit of a file name (Linux's NAME_MAX), refused here rather than
                    // as ENAMETOOLONG when the cell or its log is first made.
                    if name.len() > MAX_CELL_NAME {
                        return Err(bad(format!(
                            "cell {name:?} has a name of {} bytes: its folder and its log {{NAME}}.log must fit a file name's 255 bytes, so at most {MAX_CELL_NAME} (a shorter dataset file name or override value?)",
                            name.len()
                        )));
                    }
                    if !names.insert(name.clone()) {
                        return Err(bad(format!("two cells would share the folder {name:?} (a dataset, seed or case listed twice?)")));
                    }
                    let overrides =
                        combo.iter().map(|(k, v)| ((*k).clone(), value_text(v))).collect();
                    cells.push((
                        Cell {
                            name,
                            dataset: dataset.clone(),
                            env: d.env.clone(),
                            method,
                            seed,
                            overrides,
                        },
                        combo.clone(),
                    ));
                }
            }
        }
    }
    let plan = Plan {
        dir: dir.clone(),
        preset: grid.preset.clone(),
        cells: cells.iter().map(|(c, _)| c.clone()).collect(),
    };
    let mut configs = Vec::with_capacity(cells.len());
    for (cell, combo) in &cells {
        let mut table = base.clone();
        for (k, v) in combo {
            set_dotted(&mut table, k, (*v).clone()).map_err(&bad)?;
        }
        let text = toml::to_string(&table).map_err(|e| bad(e.to_string()))?;
        let choice =
            ConfigChoice { preset: grid.preset.clone(), file: None, seed: Some(cell.seed) };
        let file = plan.config_file(cell).display().to_string();
        choice
            .resolve_with(&cell.dataset, Some(cell.method.name()), Some((&file, &text)))
            .map_err(|e| bad(format!("cell {}: {e}", cell.name)))?;
        configs.push(text);
    }
    Ok(Expanded { plan, configs })
}
