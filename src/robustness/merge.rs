//! `naohrl merge` for the robustness unit: the shards' rounds ([`super::rounds`]) put back
//! in job order, each checked to be its shard's (by owner and seed) and present exactly
//! once, then summarised and written as one unsharded run writes them.

use std::path::Path;

use crate::shard::{ShardSet, ShardSpec};
use crate::task::EnvSpec;

use super::evaluate::grids_and_plan;
use super::rounds::{read_rounds, ROUNDS_FILE};
use super::runner::{grid_result, round_seed, RoundResult};
use super::{write_grid_outputs, Grid, RobustnessConfig, RobustnessError, RunPlan};

/// The unit's name in messages.
const UNIT: &str = "robustness";

/// The shards' rounds, checked: per grid, every round in job order.
pub struct Merged {
    pub grids: Vec<(Grid, Vec<RoundResult>)>,
    pub plan: RunPlan,
}

/// A grid's rounds as they are placed: the grid, its first job, a slot per job.
type Slots = Vec<(Grid, usize, Vec<Option<RoundResult>>)>;

/// Loads and checks the rounds of `set`, made from `cfg` (the shards' `[robustness]`)
/// with root `seed` and `env`. Every problem is reported at once, one per line.
pub fn load_shards(
    set: &ShardSet,
    cfg: &RobustnessConfig,
    seed: u64,
    env: EnvSpec<'_>,
) -> Result<Merged, RobustnessError> {
    let (grids, plan) = grids_and_plan(cfg, seed, env)
        .map_err(|e| RobustnessError::Merge(format!("{UNIT}: {e}")))?;
    let controllers = cfg.controllers.len();
    let mut offset = 0;
    let mut slots: Slots = Vec::new();
    for grid in grids {
        let jobs = controllers * grid.cells.len() * plan.rounds;
        slots.push((grid, offset, vec![None; jobs]));
        offset += jobs;
    }
    let mut problems = place_rounds(set, &mut slots, &plan, controllers)?;
    let mut grids = Vec::new();
    for (grid, first, slot) in slots {
        let missing: Vec<usize> = (0..slot.len()).filter(|&j| slot[j].is_none()).collect();
        if let Some(&j) = missing.first() {
            problems.push(format!(
                "{UNIT}: {} of the {} grid's rounds are missing (first: job {}, shard {})",
                missing.len(),
                grid.kind,
                first + j,
                ShardSpec::owner(first + j, set.count)
            ));
            continue;
        }
        grids.push((grid, slot.into_iter().flatten().collect()));
    }
    if !problems.is_empty() {
        return Err(RobustnessError::Merge(problems.join("\n")));
    }
    Ok(Merged { grids, plan })
}

/// Puts every shard's rounds into their slots; returns the problems (a shard's first
/// misplaced round stops the reading of that shard). A shard's unreadable rounds file is
/// an error of its own.
fn place_rounds(
    set: &ShardSet,
    slots: &mut Slots,
    plan: &RunPlan,
    controllers: usize,
) -> Result<Vec<String>, RobustnessError> {
    let mut problems = Vec::new();
    for (path, manifest) in &set.shards {
        let rounds = read_rounds(&path.join(ROUNDS_FILE))?;
        for (grid_name, r) in rounds {
            let Some((grid, first, slot)) = slots
                .iter_mut()
                .find(|(g, _, _)| g.kind.name() == grid_name)
            else {
                problems.push(format!(
                    "{UNIT}: shard {} has rounds of grid {grid_name:?}, which the config does not select",
                    manifest.spec()
                ));
                break;
            };
            let cells = grid.cells.len();
            if r.controller_index >= controllers || r.cell_index >= cells || r.round >= plan.rounds
            {
                problems.push(format!(
                    "{UNIT}: shard {} has a round outside the {grid_name} grid",
                    manifest.spec()
                ));
                break;
            }
            let local = (r.controller_index * cells + r.cell_index) * plan.rounds + r.round;
            let owner = ShardSpec::owner(*first + local, set.count);
            let seed = round_seed(plan.root_seed, grid, r.cell_index, r.round);
            if owner != manifest.spec() || seed != r.seed || slot[local].is_some() {
                problems.push(format!(
                    "{UNIT}: shard {} holds {grid_name} round {} of cell {} of controller {}, \
                     which is shard {owner}'s{}",
                    manifest.spec(),
                    r.round,
                    r.cell_index,
                    r.controller_index,
                    if seed != r.seed {
                        " (and its seed differs)"
                    } else {
                        ""
                    }
                ));
                break;
            }
            slot[local] = Some(r);
        }
    }
    Ok(problems)
}

/// Writes every merged grid into `dir` (the robustness directory) with the unsharded
/// run's writers; `controllers` are the configured names.
pub fn write_merged(
    dir: &Path,
    controllers: &[String],
    merged: &Merged,
) -> Result<(), RobustnessError> {
    for (grid, rounds) in &merged.grids {
        let result = grid_result(grid, controllers, &merged.plan, rounds.clone());
        write_grid_outputs(dir, &result, controllers)?;
    }
    Ok(())
}
