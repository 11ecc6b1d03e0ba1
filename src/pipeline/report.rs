//! `report.md`: every table and plot a run produced, with the paper's numbers beside ours,
//! the config and seed, and the wall time of each step. Built from the run directory's
//! files alone, so it can be regenerated at any time.

use std::fmt::Write as _;
use std::path::Path;

use crate::artifact;
use crate::config::Config;
use crate::task::Stage;

/// A step's wall time, and whether this invocation skipped it.
pub struct StepTiming {
    pub step: String,
    pub wall_time_s: f64,
    pub skipped: bool,
}

/// The paper's steady-state CoP errors (m), HRL and model-based (Section IV, Figures 8–10).
fn paper_steady_state(stage: Stage) -> (f64, f64) {
    match stage {
        Stage::Uphill => (0.0125, 0.017),
        Stage::Downhill => (0.010, 0.015),
        Stage::Rotating => (0.0155, 0.019),
    }
}

/// Splits one CSV line, honouring double quotes.
fn csv_fields(line: &str) -> Vec<String> {
    let (mut fields, mut current, mut quoted) = (Vec::new(), String::new(), false);
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ',' if !quoted => fields.push(std::mem::take(&mut current)),
            c => current.push(c),
        }
    }
    fields.push(current);
    fields
}

/// Rows of a CSV file as (header, rows).
fn read_csv(path: &Path) -> Option<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let header = csv_fields(lines.next()?);
    Some((header, lines.map(csv_fields).collect()))
}

fn column(header: &[String], name: &str) -> Option<usize> {
    header.iter().position(|h| h == name)
}

fn fmt_rate(text: &str) -> String {
    text.parse::<f64>()
        .map_or("–".into(), |v| format!("{v:.2}"))
}

/// `10°` for a slope cell, `4° @ 0.25 Hz` for a magnitude × frequency cell.
fn cell_label(values: &[String]) -> String {
    match values {
        [angle] => format!("{angle}°"),
        [magnitude, frequency] => format!("{magnitude}° @ {frequency} Hz"),
        other => other.join(" "),
    }
}

/// A robustness grid as a Markdown table: one row per controller, one column per cell.
fn grid_table(path: &Path, cell_columns: &[&str]) -> Option<String> {
    let (header, rows) = read_csv(path)?;
    let controller = column(&header, "controller")?;
    let rate = column(&header, "success_rate")?;
    let cell_idx: Vec<usize> = cell_columns
        .iter()
        .map(|c| column(&header, c))
        .collect::<Option<_>>()?;
    let mut cells: Vec<String> = Vec::new();
    let mut controllers: Vec<String> = Vec::new();
    for row in &rows {
        let cell = cell_idx.iter().map(|&i| row[i].clone()).collect::<Vec<_>>();
        let cell = cell_label(&cell);
        if !cells.contains(&cell) {
            cells.push(cell);
        }
        if !controllers.contains(&row[controller]) {
            controllers.push(row[controller].clone());
        }
    }
    let mut out = format!("| controller | {} |\n|---|", cells.join(" | "));
    out.push_str(&"---|".repeat(cells.len()));
    out.push('\n');
    for name in &controllers {
        let _ = write!(out, "| {name} |");
        for cell in &cells {
            let value = rows
                .iter()
                .find(|r| {
                    &r[controller] == name
                        && &cell_label(&cell_idx.iter().map(|&i| r[i].clone()).collect::<Vec<_>>())
                            == cell
                })
                .map_or("–".into(), |r| fmt_rate(&r[rate]));
            let _ = write!(out, " {value} |");
        }
        out.push('\n');
    }
    Some(out)
}

/// The cells of a grid where a controller is less robust than the gait (its 95% interval
/// lies wholly below the nominal gait's success rate in that cell), and the falls of any
/// controller on flat ground (a slope grid's 0° cell): the issue's "never less robust
/// than the gait" criterion, written out so that no reader has to find them in a table.
fn shortfalls(path: &Path, cell_columns: &[&str]) -> Option<String> {
    let (header, rows) = read_csv(path)?;
    let at = |name: &str| column(&header, name);
    let (controller, rate, high, falls, rounds) = (
        at("controller")?,
        at("success_rate")?,
        at("ci_high")?,
        at("falls")?,
        at("rounds")?,
    );
    let cell_idx: Vec<usize> = cell_columns.iter().map(|c| at(c)).collect::<Option<_>>()?;
    let cell = |r: &Vec<String>| cell_idx.iter().map(|&i| r[i].clone()).collect::<Vec<_>>();
    let num = |r: &Vec<String>, i: usize| r[i].parse::<f64>().ok();
    let mut below = Vec::new();
    let mut flat_falls = Vec::new();
    for r in rows.iter().filter(|r| r[controller] != "nominal") {
        let gait = rows
            .iter()
            .find(|g| g[controller] == "nominal" && cell(g) == cell(r))
            .and_then(|g| num(g, rate));
        if let (Some(gait), Some(ci_high), Some(own)) = (gait, num(r, high), num(r, rate)) {
            if ci_high < gait - 1e-12 {
                below.push(format!(
                    "{} at {} ({own:.2}, interval up to {ci_high:.2}, against the gait's {gait:.2})",
                    r[controller],
                    cell_label(&cell(r))
                ));
            }
        }
    }
    for r in &rows {
        let flat = cell_columns.len() == 1 && num(r, cell_idx[0]) == Some(0.0);
        if flat && num(r, falls).is_some_and(|f| f > 0.0) {
            flat_falls.push(format!(
                "{} ({} of {} rounds)",
                r[controller], r[falls], r[rounds]
            ));
        }
    }
    let mut out = String::new();
    if below.is_empty() {
        out.push_str("No controller is less robust than the gait in any cell (95% interval).\n");
    } else {
        let _ = writeln!(
            out,
            "**Less robust than the gait** (95% interval below the gait's rate): {}.",
            below.join("; ")
        );
    }
    if !flat_falls.is_empty() {
        let _ = writeln!(out, "**Falls on flat ground:** {}.", flat_falls.join(", "));
    }
    Some(out)
}

/// A magnitude × frequency grid as one Markdown table per controller (rows: magnitude,
/// columns: frequency), the layout of the paper's Figure 12; one row per controller with a
/// column per cell would be 70 columns wide.
fn heat_tables(path: &Path) -> Option<String> {
    let (header, rows) = read_csv(path)?;
    let controller = column(&header, "controller")?;
    let rate = column(&header, "success_rate")?;
    let magnitude = column(&header, "magnitude_deg")?;
    let frequency = column(&header, "frequency_hz")?;
    let mut controllers: Vec<&str> = Vec::new();
    let mut magnitudes: Vec<&str> = Vec::new();
    let mut frequencies: Vec<&str> = Vec::new();
    for row in &rows {
        for (list, i) in [
            (&mut controllers, controller),
            (&mut magnitudes, magnitude),
            (&mut frequencies, frequency),
        ] {
            if !list.contains(&row[i].as_str()) {
                list.push(&row[i]);
            }
        }
    }
    let mut out = String::new();
    for name in &controllers {
        let _ = write!(out, "{name}:\n\n| magnitude \\ frequency |");
        for f in &frequencies {
            let _ = write!(out, " {f} Hz |");
        }
        out.push_str("\n|---|");
        out.push_str(&"---|".repeat(frequencies.len()));
        out.push('\n');
        for m in &magnitudes {
            let _ = write!(out, "| {m}° |");
            for f in &frequencies {
                let value = rows
                    .iter()
                    .find(|r| r[controller] == *name && r[magnitude] == *m && r[frequency] == *f)
                    .map_or("–".into(), |r| fmt_rate(&r[rate]));
                let _ = write!(out, " {value} |");
            }
            out.push('\n');
        }
        out.push('\n');
    }
    Some(out)
}

/// The gait-step model's hold-out accuracy (`hgp/gait_step.json`): one gait step and open
/// loop over several against "no change" and the mean, and the measured against the
/// predicted answer of the CoP to the first action group's offset.
fn gait_step_section(out: &mut String, run_dir: &Path) {
    let path = run_dir
        .join("hgp")
        .join(crate::hgp::gait_step_artifact::JSON_FILE);
    let Some(meta) = std::fs::read_to_string(&path).ok().and_then(|text| {
        serde_json::from_str::<crate::hgp::gait_step_artifact::GaitStepJson>(&text).ok()
    }) else {
        return;
    };
    let groups: Vec<String> = meta.groups.iter().map(|g| g.join("+")).collect();
    let _ = writeln!(
        out,
        "## Hierarchical GP (gait-step planner)\n\n{} training gait steps; offsets held over each step on {}; layer 2: {} design points.\n",
        meta.train_steps,
        groups.join(", "),
        meta.layer2_points
    );
    let Some(a) = meta.accuracy else {
        out.push_str("No gait step was held out (`hgp.holdout_fraction = 0`).\n\n");
        return;
    };
    let mm = |v: [f64; 2]| format!("{:.2} / {:.2}", 1e3 * v[0], 1e3 * v[1]);
    out.push_str("Hold-out RMSE of a gait step's mean CoP error, x / y (mm), predicted open loop over k gait steps (each step's predicted error fed to the next, the offsets as walked):\n\n");
    out.push_str("| gait steps ahead | control steps | runs | model | \"no change\" |\n|---|---|---|---|---|\n");
    for o in &a.open_loop {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} |",
            o.gait_steps,
            o.control_steps,
            o.runs,
            mm(o.rmse_m),
            mm(o.rmse_no_change_m)
        );
    }
    let _ = writeln!(
        out,
        "\nThe training mean alone: {} mm. The CoP x answer to {} (m per rad of offset): measured {:+.4} (least squares on the hold-out steps), predicted {:+.4}.\n",
        mm(a.rmse_mean_m),
        groups.first().map_or("?", String::as_str),
        a.measured_slope_m_per_rad,
        a.predicted_slope_m_per_rad
    );
}

fn image(out: &mut String, run_dir: &Path, relative: &str, caption: &str) {
    if run_dir.join(relative).exists() {
        let _ = writeln!(out, "![{caption}]({relative})\n");
    }
}

/// Writes `<run dir>/report.md`.
pub fn write_report(
    run_dir: &Path,
    config: &Config,
    timings: &[StepTiming],
) -> Result<(), crate::artifact::ArtifactError> {
    let mut out = String::new();
    let _ = writeln!(out, "# naohrl report: {}\n", config.name);
    let _ = writeln!(
        out,
        "Config: [`config.toml`](config.toml) (root seed {}; every random stream is derived \
         from it). Reproduce with `naohrl run --config config.toml --run-dir <dir>`.\n",
        config.seed
    );
    out.push_str("## Wall time per step\n\n| step | wall time (s) | note |\n|---|---|---|\n");
    for t in timings {
        let note = if t.skipped {
            "up to date: time of the run that made it"
        } else {
            ""
        };
        let _ = writeln!(out, "| {} | {:.1} | {note} |", t.step, t.wall_time_s);
    }
    out.push('\n');

    if let Ok(text) = std::fs::read_to_string(run_dir.join("hgp/model.json")) {
        if let Ok(model) = serde_json::from_str::<serde_json::Value>(&text) {
            out.push_str("## Hierarchical GP: hold-out accuracy of layer 1\n\n");
            out.push_str("| output | RMSE | RMSE of \"no change\" | MSLL | MSLL of \"no change\" |\n|---|---|---|---|---|\n");
            for o in model["holdout"].as_array().into_iter().flatten() {
                let num = |k: &str| o[k].as_f64().map_or("–".into(), |v| format!("{v:.3e}"));
                let _ = writeln!(
                    out,
                    "| {} | {} | {} | {} | {} |",
                    o["name"].as_str().unwrap_or("?"),
                    num("rmse"),
                    num("rmse_no_change"),
                    num("msll"),
                    num("msll_no_change")
                );
            }
            out.push_str("\nAction table: [`hgp/action_table.csv`](hgp/action_table.csv).\n\n");
        }
    }
    gait_step_section(&mut out, run_dir);
    if run_dir.join(artifact::PRETRAIN_CURVE_SVG).exists() {
        out.push_str("## Pre-training\n\n");
        image(
            &mut out,
            run_dir,
            artifact::PRETRAIN_CURVE_SVG,
            "pre-training loss",
        );
    }
    for stage in &config.run.stages {
        let dir = format!("{}/{stage}", artifact::TRAIN_DIR);
        let Ok(table) = std::fs::read_to_string(run_dir.join(&dir).join(artifact::TABLE1_MD))
        else {
            continue;
        };
        let (hrl, mb) = paper_steady_state(*stage);
        let _ = writeln!(
            out,
            "## Training: {stage} ({})\n",
            config.stages.platform(*stage)
        );
        out.push_str(&table);
        if let Ok(paired) = std::fs::read_to_string(run_dir.join(&dir).join(artifact::PAIRED_MD)) {
            out.push('\n');
            out.push_str(&paired);
        }
        let _ = writeln!(
            out,
            "\nThe paper (Figures 8–10, Table 1): steady-state CoP error {hrl} m for HRL and \
             {mb} m for model-based; HRL settles by about episode 330.\n"
        );
        image(
            &mut out,
            run_dir,
            &format!("{dir}/{}", artifact::LEARNING_CURVE_SVG),
            "learning curves",
        );
        for method in &config.train.methods {
            image(
                &mut out,
                run_dir,
                &format!("{dir}/{method}/{}", artifact::COP_FIRST_LAST_SVG),
                &format!("{method}: CoP of the first and last episode"),
            );
        }
    }
    let robustness = run_dir.join(artifact::ROBUSTNESS_DIR);
    if robustness.exists() {
        out.push_str("## Robustness (success rate = mean walking distance / course length)\n\n");
        for (grid, cells, paper) in [
            ("uphill", &["angle_deg"][..], "The paper: 1 below 10°, 0.04 at 28°."),
            ("downhill", &["angle_deg"][..], "The paper: 1 below 12°, 0.041 at 33°."),
            (
                "rotating",
                &["magnitude_deg", "frequency_hz"][..],
                "The paper: 1 for magnitude < 8° and frequency < 0.0417 Hz; 0 at 0.25 Hz for 14°, 15°, 18°.",
            ),
            (
                "rotating-both",
                &["magnitude_deg", "frequency_hz"][..],
                "Beyond the paper (its future work): pitch and roll at once.",
            ),
        ] {
            let csv = robustness.join(format!("{grid}.csv"));
            let table = if cells.len() == 2 {
                heat_tables(&csv)
            } else {
                grid_table(&csv, cells)
            };
            let Some(table) = table else {
                continue;
            };
            let _ = writeln!(out, "### {grid}\n\n{table}\n{paper} CSV: [`robustness/{grid}.csv`](robustness/{grid}.csv).\n");
            if let Some(text) = shortfalls(&csv, cells) {
                let _ = writeln!(out, "{text}");
            }
            image(&mut out, run_dir, &format!("robustness/{grid}_success_rate.svg"), "success rate");
            image(&mut out, run_dir, &format!("robustness/{grid}_max_distance.svg"), "maximal distance");
        }
    }
    artifact::write_bytes_atomic(&run_dir.join(artifact::REPORT_FILE), out.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortfalls_name_the_cells_below_the_gait_and_the_falls_on_flat_ground() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("uphill.csv");
        std::fs::write(
            &path,
            "controller,angle_deg,platform,rounds,success_rate,ci_low,ci_high,falls\n\
             nominal,0,\"pitch:0\",20,1,1,1,0\n\
             nominal,6,\"pitch:6\",20,1,1,1,0\n\
             hrl,0,\"pitch:0\",20,0.99,0.97,1,1\n\
             hrl,6,\"pitch:6\",20,0.93,0.91,0.95,18\n\
             ddpg,6,\"pitch:6\",20,1,1,1,0\n",
        )
        .unwrap();
        let text = shortfalls(&path, &["angle_deg"]).unwrap();
        assert!(
            text.contains("hrl at 6° (0.93, interval up to 0.95, against the gait's 1.00)"),
            "{text}"
        );
        assert!(!text.contains("ddpg at"), "{text}");
        // hrl at 0°: its interval reaches the gait's rate, so no shortfall, but a fall.
        assert!(!text.contains("hrl at 0°"), "{text}");
        assert!(
            text.contains("Falls on flat ground:** hrl (1 of 20 rounds)"),
            "{text}"
        );
        std::fs::write(
            &path,
            "controller,angle_deg,platform,rounds,success_rate,ci_low,ci_high,falls\n\
             nominal,0,\"pitch:0\",20,1,1,1,0\n\
             hrl,0,\"pitch:0\",20,1,1,1,0\n",
        )
        .unwrap();
        let text = shortfalls(&path, &["angle_deg"]).unwrap();
        assert!(text.starts_with("No controller is less robust"), "{text}");
        assert!(!text.contains("Falls"), "{text}");
    }

    #[test]
    fn grid_table_puts_each_controllers_rate_under_its_cell() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.csv");
        std::fs::write(
            &path,
            "controller,magnitude_deg,frequency_hz,platform,success_rate\n\
             nominal,4,0.25,\"sine-both:4@0.25,4@0.25\",0.5\n\
             hrl,4,0.25,\"sine-both:4@0.25,4@0.25\",0.75\n",
        )
        .unwrap();
        let table = grid_table(&path, &["magnitude_deg", "frequency_hz"]).unwrap();
        assert!(table.contains("| 4° @ 0.25 Hz |"), "{table}");
        assert!(table.contains("| nominal | 0.50 |"), "{table}");
        assert!(table.contains("| hrl | 0.75 |"), "{table}");
    }

    #[test]
    fn heat_tables_put_magnitudes_in_rows_and_frequencies_in_columns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.csv");
        std::fs::write(
            &path,
            "controller,magnitude_deg,frequency_hz,platform,success_rate\n\
             nominal,2,0.1,\"sine-pitch:2@0.1\",1\n\
             nominal,2,0.25,\"sine-pitch:2@0.25\",0.5\n\
             nominal,4,0.1,\"sine-pitch:4@0.1\",0.25\n\
             hrl,2,0.1,\"sine-pitch:2@0.1\",0.75\n",
        )
        .unwrap();
        let tables = heat_tables(&path).unwrap();
        let nominal = &tables[tables.find("nominal:").unwrap()..tables.find("hrl:").unwrap()];
        assert!(
            nominal.contains("| magnitude \\ frequency | 0.1 Hz | 0.25 Hz |"),
            "{tables}"
        );
        assert!(nominal.contains("| 2° | 1.00 | 0.50 |"), "{tables}");
        // A cell the CSV lacks is a dash, not a number.
        assert!(nominal.contains("| 4° | 0.25 | – |"), "{tables}");
        let hrl = &tables[tables.find("hrl:").unwrap()..];
        assert!(hrl.contains("| 2° | 0.75 | – |"), "{tables}");
    }

    #[test]
    fn csv_fields_keep_quoted_commas() {
        assert_eq!(
            csv_fields("a,\"sine-both:7@0.25,5@0.1\",3"),
            vec!["a", "sine-both:7@0.25,5@0.1", "3"]
        );
    }
}
