//! `tipguard evaluate --closed-loop`: the simulated rover with each detector in the loop, and
//! the outcomes (did it stay upright, what did the stops cost).

use std::fmt::Write as _;
use std::time::Instant;

use tipguard_evaluate::{
    CLOSED_LOOP_DETECTORS, ClosedLoopEvaluation, NO_SUPERVISOR, ORACLE, evaluate_closed_loop,
};
use tipguard_lstm_kernel::ModelFile;

use tipguard_profile::RoverProfile;
use tipguard_rover_sim::{closed_loop_dataset, closed_loop_train_dataset};
use tipguard_supervisor::runner::load_policy_with;

use super::{Args, EvaluateCommandError, write};

/// Runs the closed-loop evaluation of `args` (`--closed-loop` set).
pub fn run(args: &Args, model: &ModelFile) -> Result<(), EvaluateCommandError> {
    let (profile, path) = RoverProfile::load_or_shipped(args.profile.as_deref())?;
    let config = &load_policy_with(args.policy.as_deref(), Some((&profile, &path)))?;
    let mut entries = if args.train_split {
        closed_loop_train_dataset()
    } else {
        closed_loop_dataset(args.seeds)
    };
    for entry in &mut entries {
        entry.scenario = entry.scenario.clone().with_rover(&profile);
    }
    let detectors = chosen_detectors(&args.detectors)?;
    let start = Instant::now();
    let evaluation = evaluate_closed_loop(
        model,
        config,
        &entries,
        &detectors,
        &profile.stopping,
        args.threads,
    )?;
    let seconds = start.elapsed().as_secs_f64();
    std::fs::create_dir_all(&args.out).map_err(|source| EvaluateCommandError::Write {
        path: args.out.clone(),
        source,
    })?;
    let json = serde_json::to_string_pretty(&evaluation).unwrap_or_default();
    let path = args.out.join("closed_loop.json");
    write(&path, &json)?;
    let leads_png = args.out.join("closed_loop_leads.png");
    if !args.no_figures {
        super::figures::episode_leads(&evaluation.leads, &leads_png)?;
    }
    if args.json {
        println!("{json}");
    } else {
        println!(
            "{} scenario runs ({}) x {} detectors in closed loop ({} profile: actuation delay {} \
             s, braking {} m/s^2) in {seconds:.1} s on {} threads",
            entries.len(),
            if args.train_split {
                "training split"
            } else {
                "held out"
            },
            detectors.len(),
            profile.name,
            profile.stopping.actuation_delay_s,
            profile.stopping.braking_decel_mps2,
            args.threads
        );
        print!("{}", table(&evaluation));
        println!("wrote {}", path.display());
        if !args.no_figures {
            println!("wrote {}", leads_png.display());
        }
    }
    Ok(())
}

/// The detectors of `--detectors` in report order, with `no_supervisor` and `oracle` always
/// (all of them when none is named).
fn chosen_detectors(named: &[String]) -> Result<Vec<&'static str>, EvaluateCommandError> {
    if let Some(name) = named
        .iter()
        .find(|n| !CLOSED_LOOP_DETECTORS.contains(&n.as_str()))
    {
        return Err(EvaluateCommandError::UnknownDetector {
            name: name.clone(),
            known: CLOSED_LOOP_DETECTORS.join(", "),
        });
    }
    Ok(CLOSED_LOOP_DETECTORS
        .iter()
        .copied()
        .filter(|d| {
            named.is_empty() || [NO_SUPERVISOR, ORACLE].contains(d) || named.iter().any(|n| n == d)
        })
        .collect())
}

/// One row per detector.
fn table(evaluation: &ClosedLoopEvaluation) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<26} {:>5} {:>7} {:>11} {:>9} {:>13} {:>16} {:>10}",
        "detector",
        "runs",
        "tipped",
        "preventable",
        "prevented",
        "false stops/h",
        "false slowdown/h",
        "lost time"
    );
    for s in &evaluation.summaries {
        let _ = writeln!(
            out,
            "{:<26} {:>5} {:>7} {:>11} {:>9} {:>13.2} {:>16.2} {:>9.2}%",
            s.detector,
            s.runs,
            s.tipped,
            s.preventable,
            s.prevented,
            s.false_stops_per_hour,
            s.false_slow_downs_per_hour,
            100.0 * s.lost_time_fraction
        );
    }
    let _ = writeln!(
        out,
        "\nagainst no supervisor, run by run (95 % Wilson intervals): of the risk runs that tip \
         over unsupervised, kept upright; of those that stay upright unsupervised, tipped by \
         the stops; runs stopped at least once"
    );
    let _ = writeln!(
        out,
        "{:<26} {:>26} {:>26} {:>26} {:>26} {:>26}",
        "detector",
        "kept",
        "kept of stoppable",
        "made worse",
        "dynamic twins stopped",
        "plain normal stopped"
    );
    for a in &evaluation.against_no_supervisor {
        let _ = writeln!(
            out,
            "{:<26} {:>26} {:>26} {:>26} {:>26} {:>26}",
            a.detector,
            a.kept.to_string(),
            a.kept_of_stoppable.to_string(),
            a.made_worse.to_string(),
            a.twins_stopped.to_string(),
            a.normal_stopped.to_string()
        );
    }
    let _ = writeln!(
        out,
        "\nthe stop window (frozen: tipguard_evaluate::stop_window): runs that tip over \
         unsupervised, stoppable when a latched stop after the IMU first differs clearly from \
         the twin's (or, without a twin, after the risk onset) keeps them upright"
    );
    let _ = writeln!(
        out,
        "{:<28} {:>5} {:>9} {:>9} {:>10} {:<30}",
        "scenario", "seed", "opens s", "tips s", "stoppable", "saving stops s"
    );
    for w in evaluation
        .stop_windows
        .iter()
        .filter(|w| w.tips_unsupervised)
    {
        let saving: Vec<String> = w
            .saving_s
            .iter()
            .map(|[a, b]| format!("{a:.2}-{b:.2}"))
            .collect();
        let _ = writeln!(
            out,
            "{:<28} {:>5} {:>9} {:>9.2} {:>10} {:<30}",
            w.scenario,
            w.seed,
            w.opens_at_s
                .map_or("never".to_owned(), |t| format!("{t:.2}")),
            w.tips_at_s.unwrap_or(f32::NAN),
            w.stoppable,
            if saving.is_empty() {
                "none".to_owned()
            } else {
                saving.join(", ")
            }
        );
    }
    let _ = writeln!(out, "\nper family, of the runs that tip over unsupervised");
    let _ = writeln!(
        out,
        "{:<26} {:<22} {:>26} {:>26}",
        "detector", "family", "kept", "kept of stoppable"
    );
    for r in &evaluation.stoppable_by_family {
        let _ = writeln!(
            out,
            "{:<26} {:<22} {:>26} {:>26}",
            r.detector,
            r.family,
            r.kept.to_string(),
            r.kept_of_stoppable.to_string()
        );
    }
    let _ = writeln!(
        out,
        "\nrisk episodes: lead needed by each stop (delay + braking at its speed) against the lead it \
         had before the moment of most danger without a supervisor"
    );
    let _ = writeln!(
        out,
        "{:<28} {:>5} {:<24} {:>10} {:>9} {:>7}",
        "scenario", "seed", "detector", "needed s", "had s", "tipped"
    );
    for l in &evaluation.leads {
        let _ = writeln!(
            out,
            "{:<28} {:>5} {:<24} {:>10.2} {:>9.2} {:>7}",
            l.scenario, l.seed, l.detector, l.required_lead_s, l.achieved_lead_s, l.tipped
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chosen_detectors_keep_the_references_and_the_report_order() {
        assert_eq!(chosen_detectors(&[]).unwrap(), CLOSED_LOOP_DETECTORS);
        let named = ["oracle".to_owned(), "tipguard".to_owned()];
        assert_eq!(
            chosen_detectors(&named).unwrap(),
            [NO_SUPERVISOR, "tipguard", ORACLE]
        );
        let e = chosen_detectors(&["tipgard".to_owned()]).unwrap_err();
        assert!(
            e.to_string().contains("\"tipgard\"") && e.to_string().contains("oracle"),
            "{e}"
        );
    }
}
