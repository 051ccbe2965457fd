//! Writes the shipped tick's per-sample trace of every trial as CSV, for offline study of the
//! residuals beside the physical guards and the ground truth.
//!
//! ```text
//! cargo run --release -p tipguard-evaluate --example dump_trace -- OUT MODEL.json POLICY.toml DIR...
//! ```
//!
//! One `OUT/<trial name>.csv` per trial: `t`, the label, each axis's combined residual ratio
//! (`max(mse_ratio, mae_ratio)`, empty on ticks without a completed forecast), the tilt
//! margin (deg) and level, the stability margin (deg) and level, and the shipped level.

use std::io::Write;

use tipguard_evaluate::replay_policy;

#[allow(dead_code, reason = "this example takes the set-up, not the scoring")]
mod common;
use common::Setup;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((out, rest)) = args.split_first() else {
        return Err("usage: dump_trace OUT MODEL.json POLICY.toml DIR...".into());
    };
    let setup = Setup::load("dump_trace", "OUT ", rest)?;
    std::fs::create_dir_all(out)?;
    for (trial, trace) in setup.trials.iter().zip(&setup.traces) {
        // The shipped policy replayed on the tick's inputs gives the tick's own levels.
        let levels = replay_policy(&setup.base, trace.shape, &trace.inputs)?;
        let path = std::path::Path::new(out).join(format!("{}.csv", trial.meta().name));
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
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
    Ok(())
}
