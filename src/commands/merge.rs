//! naohrl merge <run dir>: combines the shards of sharded `train` and `eval-robustness`
//! runs into the outputs one unsharded run writes, stamps the pipeline steps they complete
//! and rewrites `report.md` ([`crate::pipeline::merge`]). Incomplete or inconsistent
//! shards are all reported at once, nothing written, exit status 2.

use std::path::PathBuf;

use serde_json::json;

use super::{Ctx, UsageError};
use crate::pipeline::merge::{MergeError, MergedUnit};

/// Arguments of `naohrl merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The run directory whose shards to merge (default: --run-dir, else runs/<config name>/).
    #[arg(value_name = "RUN_DIR")]
    pub dir: Option<PathBuf>,
}

fn unit_json(unit: &MergedUnit) -> serde_json::Value {
    match unit {
        MergedUnit::Train {
            shards,
            trials,
            episodes,
            ..
        } => json!({
            "unit": unit.name(), "shards": shards, "trials": trials, "episodes": episodes,
        }),
        MergedUnit::Robustness {
            shards,
            grids,
            rounds,
        } => json!({
            "unit": unit.name(), "shards": shards, "grids": grids, "rounds": rounds,
        }),
    }
}

pub fn execute(ctx: &Ctx, args: &Args) -> anyhow::Result<()> {
    let run_dir = args.dir.clone().unwrap_or_else(|| ctx.run_dir.clone());
    if !run_dir.is_dir() {
        return Err(
            UsageError::Invalid(format!("{} is not a run directory", run_dir.display())).into(),
        );
    }
    ctx.begin_writing(&run_dir)?;
    let outcome = crate::pipeline::merge::merge(&run_dir).map_err(|e| match e {
        e @ (MergeError::NoShards(_) | MergeError::Refused(_)) => {
            UsageError::Invalid(e.to_string()).into()
        }
        e => anyhow::Error::from(e),
    })?;
    let merged: Vec<serde_json::Value> = outcome.units.iter().map(unit_json).collect();
    let stamped = &outcome.stamped;
    let summary = json!({
        "summary": true, "command": "merge", "run_dir": run_dir.display().to_string(),
        "merged": merged, "stamped": stamped,
    });
    ctx.emit(&summary, || {
        let mut text = format!("merged into {}:\n", run_dir.display());
        for u in &outcome.units {
            text.push_str(&format!("  {} ({} shards)\n", u.name(), u.shards()));
        }
        if !stamped.is_empty() {
            text.push_str(&format!(
                "  steps of naohrl run now up to date: {}; report.md rewritten",
                stamped.join(", ")
            ));
        }
        text.trim_end().to_string()
    });
    Ok(())
}
