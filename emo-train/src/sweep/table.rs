//! `emo-train table`: a sweep's runs as the paper's table 1.
//!
//! One row per dataset, one column per method (with its overrides), each entry the mean ±
//! standard error over seeds of the final policy's score (the paper's protocol: `agent.emo`
//! evaluated in the simulator after training), and beside it the mean of the last
//! evaluations during training; the behaviour policy's score (the dataset's episodes) in its
//! own column. Tasks without a D4RL score (Pendulum) are tabled by return. Written as
//! Markdown, CSV (one line per entry) and a PNG of the final scores with error bars.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{Cell, Plan};
use crate::curve::EvalPoint;
use crate::dataset::{behaviour, Dataset, LoadOptions};
use crate::pipeline::PipelineReport;

/// What `table` can fail on.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// The sweep's plan cannot be read.
    #[error(transparent)]
    Sweep(#[from] super::SweepError),
    /// A finished cell's report cannot be read.
    #[error("{path}: {reason}")]
    Report { path: PathBuf, reason: String },
    /// The figure cannot be drawn.
    #[error("cannot draw {path}: {reason}")]
    Plot { path: PathBuf, reason: String },
    /// An output cannot be written.
    #[error(transparent)]
    Write(#[from] crate::output::WriteError),
}

/// Mean and standard error over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Seeds.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// The standard error of the mean (sample std / sqrt n); none for one seed.
    pub se: Option<f64>,
}

impl Stats {
    /// The statistics of `xs` (none for no values).
    pub fn of(xs: &[f64]) -> Option<Stats> {
        if xs.is_empty() {
            return None;
        }
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let se = (n > 1).then(|| {
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        });
        Some(Stats { n, mean, se })
    }

    fn shown(&self) -> String {
        match self.se {
            Some(se) => format!("{:.1} ± {se:.1}", self.mean),
            None => format!("{:.1}", self.mean),
        }
    }
}

/// One entry: a dataset and a variant over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    /// The dataset's name.
    pub dataset: String,
    /// The method and its overrides.
    pub variant: String,
    /// Cells planned.
    pub planned: usize,
    /// The final policy's score (or return) over the finished seeds.
    pub final_policy: Option<Stats>,
    /// The mean of each run's last evaluations during training, over the seeds.
    pub last: Option<Stats>,
    /// How many evaluations that mean is of (the config's `score_last`).
    pub last_n: usize,
    /// Mean wall clock of a finished run, seconds.
    pub wall_seconds: Option<f64>,
}

/// The table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// Rows, in plan order.
    pub datasets: Vec<String>,
    /// Columns, in plan order.
    pub variants: Vec<String>,
    /// Whether a dataset is tabled by D4RL score (else by return).
    pub scored: BTreeMap<String, bool>,
    /// The behaviour policy's score (or return) per dataset, where its file could be read.
    pub behaviour: BTreeMap<String, Option<f64>>,
    /// The entries.
    pub entries: Vec<Entry>,
}

fn push_unique(v: &mut Vec<String>, s: String) {
    if !v.contains(&s) {
        v.push(s);
    }
}

/// The mean of a run's last `n` evaluations (scores where every one has a score).
fn last_mean(curve: &[EvalPoint], n: usize) -> Option<f64> {
    let tail = &curve[curve.len().saturating_sub(n.max(1))..];
    (!tail.is_empty()).then(|| tail.iter().map(EvalPoint::value).sum::<f64>() / tail.len() as f64)
}

fn read_report(path: &Path) -> Result<PipelineReport, TableError> {
    let bad = |reason: String| TableError::Report { path: path.into(), reason };
    let text = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))
}

/// The plan of a folder of `pipeline` runs made without a sweep (`DIR/*/report.json`): each
/// run a cell, its variant the method and its lambda, its seed the config's.
fn adopt(dir: &Path) -> Result<Plan, TableError> {
    let mut cells = Vec::new();
    let none = |reason: String| {
        TableError::Sweep(super::SweepError::Read { path: super::grid::plan_file(dir), reason })
    };
    let entries = std::fs::read_dir(dir).map_err(|e| none(format!("no sweep plan ({e})")))?;
    let mut folders: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("report.json").exists())
        .collect();
    folders.sort();
    for folder in folders {
        let path = folder.join("report.json");
        let r = read_report(&path)?;
        let bad = |reason: &str| TableError::Report { path: path.clone(), reason: reason.into() };
        let dataset = r
            .dataset
            .split(": ")
            .next()
            .filter(|d| !d.is_empty())
            .ok_or_else(|| bad("no dataset path"))?;
        let seed = r
            .config
            .parse::<toml::Table>()
            .ok()
            .and_then(|t| t.get("seed").and_then(toml::Value::as_integer))
            .unwrap_or(0);
        cells.push(Cell {
            name: folder.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            dataset: PathBuf::from(dataset),
            env: r.policy.env.clone(),
            method: r.policy.method.ok_or_else(|| bad("no method: not a pipeline report"))?,
            seed: seed as u64,
            overrides: vec![("lambda".into(), format!("{}", r.policy.lambda))],
        });
    }
    if cells.is_empty() {
        return Err(none("no sweep plan, and no run folder with a report.json in it".into()));
    }
    Ok(Plan { dir: dir.into(), preset: None, cells })
}

/// Gathers the table of the sweep in `dir` from its plan and its finished cells; a folder of
/// pipeline runs without a plan is tabled run by run ([`adopt`]).
pub fn gather(dir: &Path) -> Result<Table, TableError> {
    let plan = if super::grid::plan_file(dir).exists() { Plan::load(dir)? } else { adopt(dir)? };
    let (mut datasets, mut variants) = (Vec::new(), Vec::new());
    let mut groups: BTreeMap<(String, String), Vec<&Cell>> = BTreeMap::new();
    let mut files: BTreeMap<String, PathBuf> = BTreeMap::new();
    for cell in &plan.cells {
        push_unique(&mut datasets, cell.dataset_name());
        push_unique(&mut variants, cell.variant());
        groups.entry((cell.dataset_name(), cell.variant())).or_default().push(cell);
        files.entry(cell.dataset_name()).or_insert_with(|| cell.dataset.clone());
    }
    let mut scored = BTreeMap::new();
    let mut entries = Vec::new();
    for ((dataset, variant), cells) in &groups {
        let (mut finals, mut lasts, mut walls) = (Vec::new(), Vec::new(), Vec::new());
        let mut last_n = 0;
        for cell in cells {
            let path = plan.folder(cell).report_json();
            if !path.exists() {
                continue;
            }
            let r = read_report(&path)?;
            scored.insert(dataset.clone(), r.final_eval.score_mean.is_some());
            finals.push(r.final_eval.score_mean.unwrap_or(r.final_eval.return_mean));
            last_n = r.policy.score_last;
            if let Some(m) = last_mean(&r.policy.curve, r.policy.score_last) {
                lasts.push(m);
            }
            walls.push(r.seconds_total);
        }
        entries.push(Entry {
            dataset: dataset.clone(),
            variant: variant.clone(),
            planned: cells.len(),
            final_policy: Stats::of(&finals),
            last: Stats::of(&lasts),
            last_n,
            wall_seconds: Stats::of(&walls).map(|s| s.mean),
        });
    }
    let mut levels = BTreeMap::new();
    for (name, file) in &files {
        let level = Dataset::load(file, &LoadOptions::default()).ok().map(|ds| behaviour(&ds));
        let is_scored = level.and_then(|b| b.score).is_some();
        scored.entry(name.clone()).or_insert(is_scored);
        levels.insert(
            name.clone(),
            level.map(
                |b| if scored[name] { b.score.unwrap_or(b.return_mean) } else { b.return_mean },
            ),
        );
    }
    entries.sort_by_key(|e| {
        (
            datasets.iter().position(|d| *d == e.dataset),
            variants.iter().position(|v| *v == e.variant),
        )
    });
    Ok(Table { datasets, variants, scored, behaviour: levels, entries })
}

impl Table {
    fn entry(&self, dataset: &str, variant: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.dataset == dataset && e.variant == variant)
    }

    /// The Markdown table, with a legend.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let last_n = self.entries.iter().map(|e| e.last_n).max().unwrap_or(0);
        // Writing into a String cannot fail.
        let _ = writeln!(
            s,
            "Final policy's D4RL score (return where the task has none), mean ± standard error over seeds; \
             in brackets the mean of the last {last_n} evaluations during training; [k/n] where only k of n seeds finished.\n"
        );
        let _ = write!(s, "| dataset | behaviour |");
        for v in &self.variants {
            let _ = write!(s, " {v} |");
        }
        let _ = write!(s, "\n|---|---|");
        for _ in &self.variants {
            s.push_str("---|");
        }
        s.push('\n');
        for d in &self.datasets {
            let unit = if self.scored.get(d).copied().unwrap_or(false) { "" } else { " (return)" };
            let b =
                self.behaviour.get(d).copied().flatten().map_or("-".into(), |b| format!("{b:.1}"));
            let _ = write!(s, "| {d}{unit} | {b} |");
            for v in &self.variants {
                let cell = match self.entry(d, v) {
                    Some(e) => match (&e.final_policy, &e.last) {
                        (Some(f), last) => {
                            let mut t = f.shown();
                            if let Some(l) = last {
                                t.push_str(&format!(" ({})", l.shown()));
                            }
                            if f.n < e.planned {
                                t.push_str(&format!(" [{}/{}]", f.n, e.planned));
                            }
                            t
                        }
                        (None, _) => format!("- [0/{}]", e.planned),
                    },
                    None => String::new(),
                };
                let _ = write!(s, " {cell} |");
            }
            s.push('\n');
        }
        let _ = writeln!(
            s,
            "\nWall clock of a run, minutes (mean over finished seeds; the time of the process \
             that finished it: a stage kept from an earlier run counts nothing):\n"
        );
        let _ = write!(s, "| dataset |");
        for v in &self.variants {
            let _ = write!(s, " {v} |");
        }
        let _ = write!(s, "\n|---|");
        for _ in &self.variants {
            s.push_str("---|");
        }
        s.push('\n');
        for d in &self.datasets {
            let _ = write!(s, "| {d} |");
            for v in &self.variants {
                let w = self
                    .entry(d, v)
                    .and_then(|e| e.wall_seconds)
                    .map_or("-".into(), |w| format!("{:.1}", w / 60.0));
                let _ = write!(s, " {w} |");
            }
            s.push('\n');
        }
        s
    }

    /// One CSV line per entry (a name holding a comma or a quote is quoted, RFC 4180).
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "dataset,variant,unit,planned,seeds,final_mean,final_se,last_mean,last_se,last_n,behaviour,wall_seconds\n",
        );
        let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
        for e in &self.entries {
            let unit = if self.scored.get(&e.dataset).copied().unwrap_or(false) {
                "score"
            } else {
                "return"
            };
            let _ = writeln!(
                s,
                "{},{},{unit},{},{},{},{},{},{},{},{},{}",
                csv_field(&e.dataset),
                csv_field(&e.variant),
                e.planned,
                e.final_policy.map_or(0, |f| f.n),
                opt(e.final_policy.map(|f| f.mean)),
                opt(e.final_policy.and_then(|f| f.se)),
                opt(e.last.map(|f| f.mean)),
                opt(e.last.and_then(|f| f.se)),
                e.last_n,
                opt(self.behaviour.get(&e.dataset).copied().flatten()),
                opt(e.wall_seconds),
            );
        }
        s
    }

    /// The final scores as bars with standard-error whiskers, one group per dataset, the
    /// behaviour level as a black line over each group.
    pub fn plot(&self, path: &Path) -> Result<(), TableError> {
        use plotters::prelude::*;
        let err = |e: &dyn std::fmt::Display| TableError::Plot {
            path: path.into(),
            reason: e.to_string(),
        };
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for e in &self.entries {
            if let Some(f) = e.final_policy {
                let se = f.se.unwrap_or(0.0);
                (lo, hi) = (lo.min(f.mean - se), hi.max(f.mean + se));
            }
        }
        for b in self.behaviour.values().flatten() {
            (lo, hi) = (lo.min(*b), hi.max(*b));
        }
        let pad = 0.08 * (hi - lo);
        crate::curve::write_png(path, (1000, 600), &err, |root, labelled| {
            let mut builder = ChartBuilder::on(root);
            builder.margin(20);
            if labelled {
                builder
                    .caption("final policy, mean ± s.e. over seeds", ("sans-serif", 22))
                    .x_label_area_size(40)
                    .y_label_area_size(60);
            }
            let n = self.datasets.len().max(1) as f64;
            let mut chart =
                builder.build_cartesian_2d(0.0..n, (lo - pad)..(hi + pad)).map_err(|e| err(&e))?;
            let mut mesh = chart.configure_mesh();
            mesh.disable_x_mesh().x_labels(0);
            if labelled {
                mesh.y_desc("score");
            } else {
                mesh.disable_x_axis().disable_y_axis();
            }
            mesh.draw().map_err(|e| err(&e))?;
            let k = self.variants.len().max(1) as f64;
            let width = 0.8 / k;
            for (vi, v) in self.variants.iter().enumerate() {
                let colour = Palette99::pick(vi).to_rgba();
                let mut bars = Vec::new();
                let mut whiskers = Vec::new();
                for (di, d) in self.datasets.iter().enumerate() {
                    let Some(f) = self.entry(d, v).and_then(|e| e.final_policy) else { continue };
                    let x0 = di as f64 + 0.1 + vi as f64 * width;
                    bars.push(Rectangle::new(
                        [(x0, 0.0f64.max(lo - pad)), (x0 + width * 0.9, f.mean)],
                        colour.filled(),
                    ));
                    if let Some(se) = f.se {
                        let xm = x0 + width * 0.45;
                        whiskers.push(PathElement::new(
                            vec![(xm, f.mean - se), (xm, f.mean + se)],
                            BLACK,
                        ));
                    }
                }
                let series = chart.draw_series(bars).map_err(|e| err(&e))?;
                if labelled {
                    series.label(v.clone()).legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 10, y + 5)], colour.filled())
                    });
                }
                chart.draw_series(whiskers).map_err(|e| err(&e))?;
            }
            let levels: Vec<_> = self
                .datasets
                .iter()
                .enumerate()
                .filter_map(|(i, d)| self.behaviour.get(d).copied().flatten().map(|b| (i, b)))
                .map(|(i, b)| {
                    PathElement::new(
                        vec![(i as f64 + 0.05, b), (i as f64 + 0.95, b)],
                        BLACK.stroke_width(2),
                    )
                })
                .collect();
            chart.draw_series(levels).map_err(|e| err(&e))?;
            if labelled {
                // The dataset names under their groups, inside the plot's bottom edge.
                let names = self.datasets.iter().enumerate().map(|(i, d)| {
                    Text::new(
                        d.clone(),
                        (i as f64 + 0.1, lo - pad * 0.6),
                        ("sans-serif", 14).into_font(),
                    )
                });
                chart.draw_series(names).map_err(|e| err(&e))?;
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| err(&e))?;
            }
            Ok(())
        })?;
        Ok(())
    }
}

/// `text` as one CSV field: quoted, its quotes doubled, where it holds a comma, a quote or a
/// line break (a dataset's file name may hold any of them), as it is otherwise.
fn csv_field(text: &str) -> std::borrow::Cow<'_, str> {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\"")).into()
    } else {
        text.into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_with_commas_or_quotes_stay_one_csv_field() {
        let entry = Entry {
            dataset: "hopper,medium \"v2\"".into(),
            variant: "emo mdp.lambda=1,2".into(),
            planned: 3,
            final_policy: None,
            last: None,
            last_n: 0,
            wall_seconds: None,
        };
        let table = Table {
            datasets: vec![entry.dataset.clone()],
            variants: vec![entry.variant.clone()],
            scored: BTreeMap::new(),
            behaviour: BTreeMap::new(),
            entries: vec![entry],
        };
        let line = table.csv().lines().nth(1).unwrap().to_string();
        assert!(
            line.starts_with("\"hopper,medium \"\"v2\"\"\",\"emo mdp.lambda=1,2\",return,3,0,"),
            "{line}"
        );
        assert_eq!(csv_field("plain"), "plain");
    }
}
