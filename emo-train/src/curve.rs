//! Learning curves (the paper's figure 3): evaluation points, as CSV and as a PNG plot.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::output::{write_atomic, WriteError};

/// One evaluation of the deterministic policy in the real environment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Gradient updates (policy learning) or environment steps (online SAC) so far.
    pub step: usize,
    /// Mean undiscounted return.
    pub return_mean: f64,
    /// Its std over the episodes.
    pub return_std: f64,
    /// Mean D4RL normalised score, for the D4RL tasks.
    pub score: Option<f64>,
}

impl EvalPoint {
    /// The score where there is one, else the return: what a curve plots.
    pub fn value(&self) -> f64 {
        self.score.unwrap_or(self.return_mean)
    }
}

/// What the curve's CSV and plot failed on.
#[derive(Debug, thiserror::Error)]
pub enum CurveError {
    /// The CSV could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The plot could not be drawn or written.
    #[error("cannot draw {path}: {reason}")]
    Plot { path: String, reason: String },
}

/// The CSV: `step,return_mean,return_std,score`.
pub fn write_csv(points: &[EvalPoint], path: &Path) -> Result<(), CurveError> {
    let mut text = String::from("step,return_mean,return_std,score\n");
    for p in points {
        let score = p.score.map(|s| format!("{s:.4}")).unwrap_or_default();
        text.push_str(&format!("{},{:.4},{:.4},{score}\n", p.step, p.return_mean, p.return_std));
    }
    write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// The mean of the last `n` evaluations' [`EvalPoint::value`] (the paper's reported score).
pub fn final_score(points: &[EvalPoint], n: usize) -> Option<f64> {
    let tail = &points[points.len().saturating_sub(n)..];
    (!tail.is_empty()).then(|| tail.iter().map(EvalPoint::value).sum::<f64>() / tail.len() as f64)
}

/// A run of consecutive evaluations: where the curve was best.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Index of its first evaluation in the curve (from 0).
    pub first: usize,
    /// Evaluations in it.
    pub len: usize,
    /// Their mean [`EvalPoint::value`].
    pub mean: f64,
}

/// The `n` consecutive evaluations with the highest mean (the earliest of equals): with
/// [`final_score`] over the same `n`, how much of its best a run kept at the end (the issue's
/// late-collapse test: the last `n` within 10 points of this). `None` for fewer than `n`.
pub fn best_window(points: &[EvalPoint], n: usize) -> Option<Window> {
    if n == 0 || points.len() < n {
        return None;
    }
    let values: Vec<f64> = points.iter().map(EvalPoint::value).collect();
    let mut best = Window { first: 0, len: n, mean: f64::NEG_INFINITY };
    for (first, w) in values.windows(n).enumerate() {
        let mean = w.iter().sum::<f64>() / n as f64;
        if mean > best.mean {
            best = Window { first, len: n, mean };
        }
    }
    Some(best)
}

/// Registers DejaVu Sans for the plots' text, once per process; false where it is not
/// installed (plots are then drawn without text rather than not at all).
pub fn register_font() -> bool {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *REGISTERED.get_or_init(|| {
        const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
        match std::fs::read(FONT) {
            // Leaked once: plotters keeps the font for the process's life.
            Ok(bytes) => plotters::style::register_font(
                "sans-serif",
                plotters::style::FontStyle::Normal,
                Box::leak(bytes.into_boxed_slice()),
            )
            .is_ok(),
            Err(_) => false,
        }
    })
}

/// The drawing area [`write_png`] hands its painter.
pub type Canvas<'a> =
    plotters::drawing::DrawingArea<plotters::backend::BitMapBackend<'a>, plotters::coord::Shift>;

/// Every plot's frame: a white `size` picture drawn by `draw` (given whether text can be drawn,
/// see [`register_font`]) into a temp file of its own beside `path` (a unique name, as
/// [`crate::output::write_atomic`]'s: two processes plotting one path do not share it),
/// flushed, then renamed onto it, so a reader never sees half a picture; a failed drawing leaves
/// neither file. `err` turns a plotting or file error into the caller's error.
pub fn write_png<E>(
    path: &Path,
    size: (u32, u32),
    err: &dyn Fn(&dyn std::fmt::Display) -> E,
    draw: impl FnOnce(&Canvas<'_>, bool) -> Result<(), E>,
) -> Result<(), E> {
    use plotters::prelude::*;
    let labelled = register_font();
    let dir = crate::output::folder_of(path);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // Created exclusively, then drawn into by name: the `.png` ending picks plotters' encoder.
    let (tmp, _) = crate::output::create_temp(dir, &name, ".png").map_err(|e| err(&e))?;
    let drawn = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        draw(&root, labelled)?;
        root.present().map_err(|e| err(&e))?;
        std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| err(&e))
    })();
    match drawn {
        Ok(()) => std::fs::rename(&tmp, path)
            .and_then(|()| crate::output::sync_dir(dir))
            .map_err(|e| err(&e)),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp); // best effort: the drawing error is the one to report
            Err(e)
        }
    }
}

/// One line per named curve, score (or return) against steps.
pub fn plot_curves(
    curves: &[(String, Vec<EvalPoint>)],
    y_label: &str,
    path: &Path,
) -> Result<(), CurveError> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| CurveError::Plot {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let all = || curves.iter().flat_map(|(_, p)| p.iter());
    let x_max = all().map(|p| p.step).max().unwrap_or(1).max(1) as f64;
    // The y range of the finite values (an infinite one would make the range, and plotters'
    // search for its tick marks, endless): 0 to 1 with none, one unit either side of a flat
    // curve (wherever its level, so a flat run of negative returns is on the chart).
    let (lo, hi) = all()
        .map(EvalPoint::value)
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = match (lo.is_finite(), hi > lo) {
        (false, _) => (0.0, 1.0),
        (true, false) => (lo - 1.0, lo + 1.0),
        (true, true) => (lo, hi),
    };
    let pad = 0.05 * (hi - lo);
    crate::curve::write_png(path, (900, 600), &err, |root, labelled| {
        let mut builder = ChartBuilder::on(root);
        builder.margin(20);
        if labelled {
            builder
                .caption(
                    "learning curve (deterministic policy, real environment)",
                    ("sans-serif", 22),
                )
                .x_label_area_size(50)
                .y_label_area_size(70);
        }
        let mut chart =
            builder.build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad)).map_err(|e| err(&e))?;
        let mut mesh = chart.configure_mesh();
        if labelled {
            mesh.x_desc("steps").y_desc(y_label);
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| err(&e))?;
        for (k, (name, points)) in curves.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            let series = chart
                .draw_series(LineSeries::new(
                    points.iter().map(|p| (p.step as f64, p.value())),
                    colour.stroke_width(2),
                ))
                .map_err(|e| err(&e))?;
            if labelled {
                series.label(name.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
        }
        if labelled && curves.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }
        Ok(())
    })
}

/// The summary JSON of the OfflineRL-Kit MOPO runner (the reference this project measures its
/// `mopo` against): the D4RL score (x 100) after each epoch of `step_per_epoch` updates.
#[derive(Debug, Deserialize)]
struct KitSummary {
    per_epoch_normalized_score_x100: Vec<f64>,
    step_per_epoch: usize,
}

/// `emo-train curves`: learning curves side by side in one PNG, one line per file: a pipeline
/// run's `report.json` (named by its folder), or an OfflineRL-Kit MOPO runner's summary JSON
/// (named by its file), so that the reference and this project's runs share one figure.
pub fn plot_runs(reports: &[std::path::PathBuf], out: &Path) -> Result<(), CurveError> {
    let mut curves = Vec::new();
    for path in reports {
        let bad = |reason: String| CurveError::Plot { path: path.display().to_string(), reason };
        let text = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let name = |p: Option<&Path>| {
            p.and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| path.display().to_string())
        };
        let empty = || bad("it holds no evaluation to draw".into());
        let points = match serde_json::from_slice::<crate::pipeline::PipelineReport>(&text) {
            Ok(report) => {
                if report.policy.curve.is_empty() {
                    return Err(empty());
                }
                curves.push((name(path.parent()), report.policy.curve));
                continue;
            }
            Err(e) => serde_json::from_slice::<KitSummary>(&text).map_err(|_| {
                bad(format!("neither a pipeline report.json ({e}) nor an OfflineRL-Kit summary"))
            })?,
        };
        if points.per_epoch_normalized_score_x100.is_empty() {
            return Err(empty());
        }
        let curve = points
            .per_epoch_normalized_score_x100
            .iter()
            .enumerate()
            .map(|(k, &score)| EvalPoint {
                step: (k + 1) * points.step_per_epoch,
                return_mean: f64::NAN,
                return_std: f64::NAN,
                score: Some(score),
            })
            .collect();
        curves
            .push((format!("OfflineRL-Kit {}", name(Some(path)).trim_end_matches(".json")), curve));
    }
    let label = if curves.iter().flat_map(|(_, p)| p).any(|p| p.score.is_some()) {
        "D4RL normalised score"
    } else {
        "return"
    };
    plot_curves(&curves, label, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_window_is_the_highest_run_of_consecutive_evaluations() {
        let curve: Vec<EvalPoint> = [1.0, 5.0, 9.0, 7.0, 2.0, 8.0, 8.0]
            .iter()
            .enumerate()
            .map(|(i, &v)| EvalPoint { step: i, return_mean: v, return_std: 0.0, score: None })
            .collect();
        assert_eq!(best_window(&curve, 2), Some(Window { first: 2, len: 2, mean: 8.0 }));
        assert_eq!(best_window(&curve, 3).map(|w| w.first), Some(1)); // 7.0, ahead of 6.0
        assert_eq!(best_window(&curve, 7).map(|w| w.first), Some(0));
        assert_eq!(best_window(&curve, 8), None);
        assert_eq!(final_score(&curve, 2), Some(8.0));
    }

    #[test]
    fn a_png_is_written_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("emo-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.png");
        let err = |e: &dyn std::fmt::Display| e.to_string();
        write_png(&path, (40, 30), &err, |_, _| Ok(())).unwrap();
        assert!(std::fs::read(&path).unwrap().starts_with(b"\x89PNG"));
        let failed = dir.join("q.png");
        let e = write_png(&failed, (40, 30), &err, |_, _| Err("no data".to_string()));
        assert_eq!(e, Err("no data".to_string()));
        assert!(!failed.exists());
        // A file of the old fixed temp name (another process's picture half drawn) is not
        // touched, and no temp file is left beside the outputs.
        let others = dir.join("p.tmp.png");
        std::fs::write(&others, b"another process's").unwrap();
        write_png(&path, (40, 30), &err, |_, _| Ok(())).unwrap();
        assert_eq!(std::fs::read(&others).unwrap(), b"another process's");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["p.png", "p.tmp.png"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn curves_with_no_finite_spread_are_drawn_and_runs_with_no_points_refused() {
        let dir = std::env::temp_dir().join(format!("emo-curves-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let point = |step, v| EvalPoint { step, return_mean: v, return_std: 0.0, score: None };
        // Each of these once made a y range with an infinite end, and drawing it never ended.
        for (k, points) in [
            vec![],
            vec![point(1, -250.0), point(2, -250.0)],
            vec![point(1, 3.0), point(2, f64::INFINITY)],
            vec![point(1, f64::NAN)],
        ]
        .into_iter()
        .enumerate()
        {
            let path = dir.join(format!("c{k}.png"));
            plot_curves(&[("run".into(), points)], "return", &path).unwrap();
            assert!(std::fs::read(&path).unwrap().starts_with(b"\x89PNG"));
        }
        let kit = dir.join("kit.json");
        std::fs::write(&kit, r#"{"per_epoch_normalized_score_x100": [], "step_per_epoch": 1000}"#)
            .unwrap();
        let e = plot_runs(std::slice::from_ref(&kit), &dir.join("k.png")).unwrap_err().to_string();
        assert!(e.contains("kit.json") && e.contains("no evaluation"), "{e}");
        assert!(!dir.join("k.png").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
