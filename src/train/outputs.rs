//! What a method's and a stage's directories hold once every trial is done: written by an
//! unsharded `train` and by `naohrl merge` alike, from the trials' records.

use std::path::{Path, PathBuf};

use super::record::{
    read_episodes_csv, read_evaluations_csv, write_episodes_csv, write_evaluations_csv,
    EpisodeRecord, EvalRecord,
};
use super::{figures, table, Method, TrainError};
use crate::artifact::{
    EPISODES_FILE, EVALUATIONS_FILE, LEARNING_CURVE_SVG, PAIRED_CSV, PAIRED_MD, TABLE1_CSV,
    TABLE1_MD,
};
use crate::task::Stage;

/// The method's `episodes.csv`, `evaluations.csv` and `learning_curve.svg` from every
/// trial's records (trial order): what an unsharded run and `naohrl merge` write.
pub fn write_method_outputs(
    out: &Path,
    stage: Stage,
    method: Method,
    trials: usize,
    records: &[EpisodeRecord],
    evaluations: &[EvalRecord],
) -> Result<(), TrainError> {
    write_episodes_csv(&out.join(EPISODES_FILE), records)?;
    write_evaluations_csv(&out.join(EVALUATIONS_FILE), evaluations)?;
    let curves = figures::MethodCurves {
        method,
        trials,
        evaluation: table::eval_curve(evaluations),
        training: table::curve(records),
    };
    if curves.has_data() {
        figures::learning_curves(&out.join(LEARNING_CURVE_SVG), stage.name(), &[curves])?;
    }
    Ok(())
}

/// Writes the stage-level curves and Table 1 over every method with an `episodes.csv`
/// (learned − nominal pairs each method with `nominal`'s evaluations when it is there).
pub fn write_stage_outputs(
    stage_dir: &Path,
    stage: Stage,
    summary: &table::SummaryOptions,
) -> Result<Vec<table::Table1Row>, TrainError> {
    let mut found = Vec::new();
    for m in Method::ALL {
        let csv: PathBuf = stage_dir.join(m.name()).join(EPISODES_FILE);
        if !csv.exists() {
            continue;
        }
        let records = read_episodes_csv(&csv)?;
        let evals_path = stage_dir.join(m.name()).join(EVALUATIONS_FILE);
        let evals = if evals_path.exists() {
            read_evaluations_csv(&evals_path)?
        } else {
            Vec::new()
        };
        found.push((m, records, evals));
    }
    let nominal: Option<Vec<EvalRecord>> = found
        .iter()
        .find(|(m, _, e)| *m == Method::Nominal && !e.is_empty())
        .map(|(_, _, e)| e.clone());
    let mut curves = Vec::new();
    let mut rows = Vec::new();
    for (m, records, evals) in &found {
        let row = if evals.is_empty() {
            table::table1_row(*m, records, summary.settle_tolerance)
        } else {
            let base = nominal.as_deref().filter(|_| *m != Method::Nominal);
            table::table1_row_from_evaluations(
                *m,
                records,
                evals,
                base,
                summary.settle_tolerance,
                summary.steady_state_evals,
            )
        };
        curves.push(figures::MethodCurves {
            method: *m,
            trials: row.trials,
            evaluation: table::eval_curve(evals),
            training: table::curve(records),
        });
        rows.push(row);
    }
    if curves.iter().any(figures::MethodCurves::has_data) {
        figures::learning_curves(&stage_dir.join(LEARNING_CURVE_SVG), stage.name(), &curves)?;
    }
    table::write_table1(
        &stage_dir.join(TABLE1_CSV),
        &stage_dir.join(TABLE1_MD),
        &rows,
    )?;
    let evaluated: Vec<(Method, &[EvalRecord])> =
        found.iter().map(|(m, _, e)| (*m, e.as_slice())).collect();
    let paired = table::paired_rows(&evaluated, summary.steady_state_evals);
    if !paired.is_empty() {
        table::write_paired(
            &stage_dir.join(PAIRED_CSV),
            &stage_dir.join(PAIRED_MD),
            &paired,
        )?;
    }
    Ok(rows)
}
