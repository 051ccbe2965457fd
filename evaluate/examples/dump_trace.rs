//! Writes the shipped tick's per-sample trace of every trial as CSV, for offline study of the
//! residuals beside the physical guards and the ground truth.
//!
//! ```text
//! cargo run --release -p tipguard-evaluate --example dump_trace -- MODEL.json POLICY.toml OUT DIR...
//! ```
//!
//! One `OUT/<trial>.csv` per trial: `t`, the label, each axis's combined residual ratio
//! (`max(mse_ratio, mae_ratio)`, empty on ticks without a completed forecast), the tilt
//! margin (deg) and level, the stability margin (deg) and level, and the shipped level.

use std::io::Write;

use tipguard_evaluate::{replay_policy, run_trial};
use tipguard_lstm_kernel::ModelFile;
use tipguard_trials::{Trial, csv_files};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, policy, out, dirs @ ..] = &args[..] else {
        return Err("usage: dump_trace MODEL.json POLICY.toml OUT DIR...".into());
    };
    let model = ModelFile::load(model)?;
    let base = tipguard_core::policy_for_model(
        &tipguard_policies::PolicyConfig::from_toml_str(&std::fs::read_to_string(policy)?)?,
        &model,
    );
    std::fs::create_dir_all(out)?;
    for d in dirs {
        for f in csv_files(d)? {
            let trial = Trial::load_any(&f)?;
            let (_, trace) = run_trial(&model, &base, &trial)?;
            let levels = replay_policy(&base, trace.shape, &trace.inputs)?;
            let name = f.file_stem().and_then(|s| s.to_str()).unwrap_or("trial");
            let mut w = std::io::BufWriter::new(std::fs::File::create(
                std::path::Path::new(out).join(format!("{name}.csv")),
            )?);
            writeln!(
                w,
                "t,label,r_ax,r_ay,r_az,r_gx,r_gy,r_gz,tilt_margin_deg,tilt_level,stab_margin_deg,stab_level,level"
            )?;
            let t0 = trial.stamps_ns()[0];
            for (i, input) in trace.inputs.iter().enumerate() {
                let t = (trial.stamps_ns()[i] - t0) as f64 * 1e-9;
                let label = trial.labels().map_or("", |l| l[i].as_str());
                write!(w, "{t:.3},{label}")?;
                for axis in 0..6 {
                    match &input.residual {
                        Some(r) => write!(w, ",{:.3}", r.mse_ratio[axis].max(r.mae_ratio[axis]))?,
                        None => write!(w, ",")?,
                    }
                }
                match &input.tilt {
                    Some(r) => write!(w, ",{:.2},{}", r.margin_rad.to_degrees(), r.level as u8)?,
                    None => write!(w, ",,")?,
                }
                match &input.stability {
                    Some(r) => write!(w, ",{:.2},{}", r.margin_rad.to_degrees(), r.level as u8)?,
                    None => write!(w, ",,")?,
                }
                writeln!(w, ",{}", levels[i] as u8)?;
            }
        }
    }
    Ok(())
}
