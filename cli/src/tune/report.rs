//! The study's report: `report.md` (the best configurations as the paper's Tables 2 and 3,
//! the finalists' detection, every trial), `trials.csv`, `loss_by_budget.png` (validation
//! loss against budget, one line per configuration, coloured by bracket) and
//! `best_so_far.png` (the best full-budget loss against study wall time, beside the studies
//! given with `--compare`).

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;
use tipguard_training::tune::db::{Status, TrialRow};
use tipguard_training::tune::space::Space;
use tipguard_training::tune::{Finalist, Study, hyperband};

use crate::train::report::{DrawResult, font, wrap};
use tipguard_plot::PlotError;

/// Rows of the best-configurations table.
const BEST_ROWS: usize = 10;

/// The best finished full-budget trials, best first.
fn best_full(space: &Space, rows: &[TrialRow]) -> Vec<TrialRow> {
    let mut v: Vec<TrialRow> = rows
        .iter()
        .filter(|r| r.status == Status::Done && r.epochs >= space.budget.full_epochs())
        .cloned()
        .collect();
    v.sort_by(|a, b| a.loss().total_cmp(&b.loss()).then(a.id.cmp(&b.id)));
    v
}

/// `report.md`.
pub fn markdown(
    study: &Study,
    space: &Space,
    rows: &[TrialRow],
    finalists: &[Finalist],
    quantile: f64,
) -> String {
    let mut s = String::new();
    let done = rows.iter().filter(|r| r.status == Status::Done).count();
    let failed = rows.iter().filter(|r| r.status == Status::Failed).count();
    let configs = rows
        .iter()
        .map(|r| r.slot.config_id)
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let at_full = rows
        .iter()
        .filter(|r| r.epochs >= space.budget.full_epochs())
        .count();
    let wall = rows.iter().filter_map(|r| r.finished).fold(0.0, f64::max);
    let epochs: usize = rows.iter().filter_map(|r| r.epochs_run).sum();
    let train_s: f64 = rows.iter().filter_map(|r| r.train_seconds).sum();
    let _ = writeln!(s, "# tipguard tune: {} study\n", study.method.as_str());
    let _ = writeln!(
        s,
        "Seed {}, {} iterations, budgets {:?} epochs (eta {:.3}), patience {}. \
         {configs} configurations, {} training runs ({done} finished, {failed} failed), \
         {at_full} at the full budget; {epochs} epochs of the schedule (a promoted run counts \
         the epochs it went on from, or kept when early stopping had ended them) in {:.0} s \
         of training, {:.0} s of study wall time ({:.2} epochs of the schedule per second of \
         wall time).\n",
        study.seed,
        study.iterations,
        hyperband::budgets(&space.budget)
            .iter()
            .map(|b| b.round() as usize)
            .collect::<Vec<_>>(),
        space.budget.eta,
        study.patience,
        rows.len(),
        train_s,
        wall,
        epochs as f64 / wall.max(1e-9)
    );
    let _ = writeln!(
        s,
        "The objective is the best validation loss (MSE over the validation split's normal \
         windows, normalised units, windows every 10 samples); the test split is never seen.\n"
    );
    let _ = writeln!(
        s,
        "## Best configurations at the full budget (the paper's Tables 2 and 3)\n"
    );
    let _ = writeln!(
        s,
        "| rank | units | input | output | step | dropout | learning rate | val loss | val R^2 | epochs (best) |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for (i, r) in best_full(space, rows).iter().take(BEST_ROWS).enumerate() {
        let c = &r.config;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} | {:.2e} | {:.5} | {:.4} | {} ({}) |",
            i + 1,
            c.hidden,
            c.input_len,
            c.output_len,
            if c.step == 1 {
                "none".to_string()
            } else {
                c.step.to_string()
            },
            c.dropout,
            c.learning_rate,
            r.loss(),
            r.val_r2.unwrap_or(f64::NAN),
            r.epochs_run.unwrap_or(0),
            r.best_epoch.unwrap_or(0)
        );
    }
    let _ = writeln!(
        s,
        "\n## Finalists: detection on the searched trials\n\nThresholds: the {} quantile of \
         the training split's per-axis forecast MSE; a forecast is flagged when at least {} \
         axes are over. Risk forecasts: those touching a tip-over risk in the training and \
         validation trials (training fits normal windows only); normal forecasts: the \
         validation split's. J = risk flagged - normal flagged chooses the model (the loss \
         does when no risk window exists). The first row is the model in `model.json`.\n",
        quantile,
        tipguard_training::tune::DETECTION_AXES
    );
    let _ = writeln!(
        s,
        "| configuration | val loss | risk forecasts flagged | normal forecasts flagged | J | risk forecasts |\n|---|---|---|---|---|---|"
    );
    for f in finalists {
        match f.detection {
            Some(d) => {
                let _ = writeln!(
                    s,
                    "| {} | {:.5} | {:.3} | {:.3} | {:.3} | {} |",
                    f.row.config.describe(),
                    f.row.loss(),
                    d.risk_flagged,
                    d.normal_flagged,
                    d.score(),
                    d.risk_windows
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "| {} | {:.5} | no risk window in the searched trials | | | 0 |",
                    f.row.config.describe(),
                    f.row.loss()
                );
            }
        }
    }
    let _ = writeln!(s, "\n## Every trial\n");
    let _ = writeln!(
        s,
        "| id | iteration | stage | config | epochs | origin | status | val loss | val R^2 | epochs run | train s | finished at s | configuration |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {:.0} | {} |",
            r.id,
            r.slot.iteration,
            r.slot.stage,
            r.slot.config_id,
            r.epochs,
            r.origin.as_str(),
            r.status.as_str(),
            r.val_loss.map_or("-".into(), |v| format!("{v:.5}")),
            r.val_r2.map_or("-".into(), |v| format!("{v:.4}")),
            r.epochs_run.unwrap_or(0),
            r.train_seconds.unwrap_or(0.0),
            r.finished.unwrap_or(f64::NAN),
            r.config.describe()
        );
    }
    s
}

/// `trials.csv`: one line per trial.
pub fn csv(rows: &[TrialRow]) -> String {
    let mut s = String::from(
        "id,iteration,stage,config_id,epochs,origin,status,val_loss,val_r2,epochs_run,best_epoch,train_seconds,started,finished,hidden,input_len,output_len,step,dropout,learning_rate\n",
    );
    for r in rows {
        let c = &r.config;
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.id,
            r.slot.iteration,
            r.slot.stage,
            r.slot.config_id,
            r.epochs,
            r.origin.as_str(),
            r.status.as_str(),
            opt(r.val_loss),
            opt(r.val_r2),
            r.epochs_run.map_or(String::new(), |v| v.to_string()),
            r.best_epoch.map_or(String::new(), |v| v.to_string()),
            opt(r.train_seconds),
            r.started,
            opt(r.finished),
            c.hidden,
            c.input_len,
            c.output_len,
            c.step,
            c.dropout,
            c.learning_rate
        );
    }
    s
}

/// Draws the two figures into `dir`.
pub fn draw(
    dir: &Path,
    study: &Study,
    space: &Space,
    rows: &[TrialRow],
    others: &[(String, Vec<TrialRow>)],
) -> Result<(), PlotError> {
    font()?;
    let p = dir.join("loss_by_budget.png");
    wrap(p.clone(), loss_by_budget(&p, space, rows))?;
    let p = dir.join("best_so_far.png");
    let mut studies = vec![(study.method.as_str().to_string(), rows.to_vec())];
    studies.extend(others.iter().cloned());
    wrap(p.clone(), best_so_far(&p, space, &studies))
}

fn loss_range<'a>(losses: impl Iterator<Item = &'a TrialRow>) -> (f64, f64) {
    let (lo, hi) = losses
        .filter(|r| r.status == Status::Done)
        .map(TrialRow::loss)
        .filter(|l| l.is_finite() && *l > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), l| {
            (lo.min(l), hi.max(l))
        });
    if lo.is_finite() {
        (lo * 0.9, hi * 1.1)
    } else {
        (0.1, 1.0)
    }
}

fn loss_by_budget(path: &Path, space: &Space, rows: &[TrialRow]) -> DrawResult<()> {
    let root = BitMapBackend::new(path, (900, 550)).into_drawing_area();
    root.fill(&WHITE)?;
    let (lo, hi) = loss_range(rows.iter());
    let max = space.budget.max_epochs * 1.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "validation loss against budget, a line per configuration",
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..max, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("budget, epochs")
        .y_desc("validation loss")
        .y_label_formatter(&|v| format!("{v:.3}"))
        .draw()?;
    let brackets = hyperband::stages_max(&space.budget);
    let colour = |b: usize| Palette99::pick(b).to_rgba();
    for b in 0..brackets {
        let s = brackets - 1 - b;
        let mut drawn = false;
        let mut ids: Vec<usize> = rows
            .iter()
            .filter(|r| r.slot.iteration % brackets == b)
            .map(|r| r.slot.config_id)
            .collect();
        ids.dedup();
        for id in ids {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.slot.config_id == id && r.status == Status::Done)
                .map(|r| (r.epochs as f64, r.loss()))
                .collect();
            let series =
                chart.draw_series(LineSeries::new(pts.clone(), colour(b)).point_size(3))?;
            if !drawn {
                series
                    .label(match s {
                        0 => "bracket of 1 stage (full budget only)".to_string(),
                        s => format!("bracket of {} stages", s + 1),
                    })
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour(b)));
                drawn = true;
            }
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The best full-budget loss after each finished full-budget trial, against wall time.
fn incumbent(space: &Space, rows: &[TrialRow]) -> Vec<(f64, f64)> {
    let mut done: Vec<&TrialRow> = rows
        .iter()
        .filter(|r| r.status == Status::Done && r.epochs >= space.budget.full_epochs())
        .collect();
    done.sort_by(|a, b| {
        a.finished
            .unwrap_or(0.0)
            .total_cmp(&b.finished.unwrap_or(0.0))
    });
    let mut best = f64::INFINITY;
    let mut out = Vec::new();
    for r in done {
        let l = r.loss();
        if l < best {
            if best.is_finite() {
                out.push((r.finished.unwrap_or(0.0), best));
            }
            best = l;
        }
        out.push((r.finished.unwrap_or(0.0), best));
    }
    out
}

fn best_so_far(path: &Path, space: &Space, studies: &[(String, Vec<TrialRow>)]) -> DrawResult<()> {
    let root = BitMapBackend::new(path, (900, 550)).into_drawing_area();
    root.fill(&WHITE)?;
    let curves: Vec<(String, Vec<(f64, f64)>)> = studies
        .iter()
        .map(|(n, rows)| (n.clone(), incumbent(space, rows)))
        .collect();
    let t_max = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.0))
        .fold(1.0, f64::max)
        * 1.05;
    let (lo, hi) = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.1))
        .filter(|l| l.is_finite() && *l > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), l| {
            (lo.min(l), hi.max(l))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo * 0.95, hi * 1.05)
    } else {
        (0.1, 1.0)
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "best full-budget validation loss so far",
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..t_max, lo..hi)?;
    chart
        .configure_mesh()
        .x_desc("study wall time, s")
        .y_desc("validation loss")
        .y_label_formatter(&|v| format!("{v:.3}"))
        .draw()?;
    for (i, (name, c)) in curves.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(c.clone(), colour.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
