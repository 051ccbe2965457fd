//! What the tuning examples share: the command line (MODEL.json POLICY.toml DIR...), one
//! tick trace per trial, and scoring a candidate's level timelines into a summary.

use tipguard_evaluate::{ScoringConfig, Summary, TickTrace, Timeline, run_trial, score_trial};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_trials::{Events, Trial, csv_files};
use tipguard_wire::Level;

/// The trials, their tick traces and events, and the policy they were run with.
pub struct Setup {
    /// The policy file with the model's thresholds applied (as the supervisor does).
    pub base: PolicyConfig,
    /// Every trial of the folders given.
    pub trials: Vec<Trial>,
    /// The shipped tick's trace on each trial.
    pub traces: Vec<TickTrace>,
    /// Each trial's ground-truth events, if labelled.
    pub events: Vec<Option<Events>>,
    /// The default scoring.
    pub scoring: ScoringConfig,
}

impl Setup {
    /// Reads `MODEL.json POLICY.toml DIR...` from the command line and runs the shipped tick
    /// once over every trial; `name` is the example's, for the usage line.
    pub fn from_args(name: &str) -> Result<Setup, Box<dyn std::error::Error>> {
        let args: Vec<String> = std::env::args().skip(1).collect();
        Setup::load(name, "", &args)
    }

    /// [`Setup::from_args`] from `MODEL.json POLICY.toml DIR...` given as `args`; `usage` is
    /// what the example's usage line puts before them.
    pub fn load(
        name: &str,
        usage: &str,
        args: &[String],
    ) -> Result<Setup, Box<dyn std::error::Error>> {
        let [model, policy, dirs @ ..] = args else {
            return Err(format!("usage: {name} {usage}MODEL.json POLICY.toml DIR...").into());
        };
        let model = ModelFile::load(model)?;
        let base = tipguard_core::policy_for_model(
            &tipguard_policies::PolicyConfig::from_toml_str(&std::fs::read_to_string(policy)?)?,
            &model,
        );
        let mut trials = Vec::new();
        for d in dirs {
            for f in csv_files(d)? {
                trials.push(Trial::load_any(f)?);
            }
        }
        let traces = trials
            .iter()
            .map(|t| run_trial(&model, &base, t).map(|(_, trace)| trace))
            .collect::<Result<_, _>>()?;
        let events = trials.iter().map(Events::from_trial).collect();
        Ok(Setup {
            base,
            trials,
            traces,
            events,
            scoring: ScoringConfig::default(),
        })
    }

    /// Scores the level timeline `levels` gives for each trial (with its trace) over all
    /// trials.
    pub fn summarise(
        &self,
        mut levels: impl FnMut(&Trial, &TickTrace) -> Result<Vec<Level>, Box<dyn std::error::Error>>,
    ) -> Result<Summary, Box<dyn std::error::Error>> {
        let mut scores = Vec::new();
        for ((trial, trace), ev) in self.trials.iter().zip(&self.traces).zip(&self.events) {
            let timeline = Timeline {
                stamps_ns: trial.stamps_ns().to_vec(),
                levels: levels(trial, trace)?,
            };
            scores.push(score_trial(
                &timeline,
                ev.as_ref(),
                trial.labels(),
                trial.truth(),
                &self.scoring,
            )?);
        }
        Ok(Summary::new(&scores))
    }
}
