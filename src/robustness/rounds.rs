//! A robustness shard's rounds as CSV (`rounds.csv`), numbers in Rust's shortest
//! round-trip form so that `naohrl merge` reproduces them bit for bit.

use std::io::Write;
use std::path::Path;

use super::runner::{RoundEnd, RoundResult};
use crate::shard::ShardError;

/// A robustness shard's rounds.
pub const ROUNDS_FILE: &str = "rounds.csv";

/// The header of a robustness shard's [`ROUNDS_FILE`].
const ROUNDS_HEADER: &str =
    "grid,controller_index,cell_index,round,seed,steps,end,walked_m,distance_m";

/// Writes a robustness shard's rounds (`(grid name, round)`), numbers in Rust's shortest
/// round-trip form so that merging reproduces them bit for bit.
pub fn write_rounds(path: &Path, rounds: &[(&str, &RoundResult)]) -> Result<(), ShardError> {
    crate::artifact::write_atomic(path, |w| {
        writeln!(w, "{ROUNDS_HEADER}")?;
        for (grid, r) in rounds {
            writeln!(
                w,
                "{grid},{},{},{}",
                r.controller_index,
                r.cell_index,
                r.csv_tail()
            )?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Reads a [`ROUNDS_FILE`] written by [`write_rounds`].
pub fn read_rounds(path: &Path) -> Result<Vec<(String, RoundResult)>, ShardError> {
    let fail = |line: usize, message: String| ShardError::Corrupt {
        path: path.display().to_string(),
        message: format!("line {line}: {message}"),
    };
    let bytes = crate::artifact::read_bytes(path)?;
    let text = String::from_utf8(bytes).map_err(|_| fail(1, "not UTF-8 text".into()))?;
    let mut lines = text.lines();
    if lines.next() != Some(ROUNDS_HEADER) {
        return Err(fail(1, format!("header is not {ROUNDS_HEADER:?}")));
    }
    let mut out = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 9 {
            return Err(fail(i + 2, format!("{} fields, expected 9", f.len())));
        }
        let int = |k: usize| -> Result<u64, ShardError> {
            f[k].parse()
                .map_err(|_| fail(i + 2, format!("field {} is {:?}", k + 1, f[k])))
        };
        let real = |k: usize| -> Result<f64, ShardError> {
            f[k].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| fail(i + 2, format!("field {} is {:?}", k + 1, f[k])))
        };
        let end = [RoundEnd::Fall, RoundEnd::EndOfPlatform, RoundEnd::Limit]
            .into_iter()
            .find(|e| e.name() == f[6])
            .ok_or_else(|| fail(i + 2, format!("unknown round end {:?}", f[6])))?;
        out.push((
            f[0].to_string(),
            RoundResult {
                controller_index: int(1)? as usize,
                cell_index: int(2)? as usize,
                round: int(3)? as usize,
                seed: int(4)?,
                steps: int(5)? as usize,
                end,
                walked_m: real(7)?,
                distance_m: real(8)?,
            },
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounds_round_trip_bit_for_bit() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join(ROUNDS_FILE);
        let r = RoundResult {
            controller_index: 1,
            cell_index: 3,
            round: 7,
            seed: u64::MAX - 5,
            steps: 42,
            end: RoundEnd::EndOfPlatform,
            walked_m: 0.1 + 0.2,
            distance_m: 1.0 / 3.0,
        };
        let fall = RoundResult {
            end: RoundEnd::Fall,
            walked_m: -1e-300,
            ..r.clone()
        };
        write_rounds(&path, &[("uphill", &r), ("rotating-both", &fall)]).unwrap();
        let back = read_rounds(&path).unwrap();
        assert_eq!(
            back,
            vec![
                ("uphill".to_string(), r),
                ("rotating-both".to_string(), fall)
            ]
        );
        std::fs::write(&path, format!("{ROUNDS_HEADER}\nuphill,1,2\n")).unwrap();
        assert!(read_rounds(&path).is_err());
    }
}
