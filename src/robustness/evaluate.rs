//! The robustness stage: a `[robustness]` section's grids, plan and controllers, checked
//! with an environment before any round runs ([`prepare`]); then every grid's rounds
//! ([`evaluate`]), written as that grid's outputs, or a shard's share of them
//! ([`crate::shard`]: job j over all selected grids in order, j mod N = I − 1) kept for
//! [`write_shard`]. Progress and printed results are the caller's, through an
//! [`Observer`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::control::feedback::FeedbackConfig;
use crate::shard::{Manifest, ShardSpec, MANIFEST_FORMAT, SHARDS_DIR};
use crate::task::config::{PlatformPhase, TaskConfig};
use crate::task::EnvSpec;

use super::controllers::{resolve_controllers, Sources};
use super::rounds::{write_rounds, ROUNDS_FILE};
use super::runner::{grid_result, run_grid_jobs, RoundResult};
use super::{
    course_length_m, write_grid_outputs, ControllerEntry, Grid, GridResult, RobustnessConfig,
    RobustnessError, RunPlan,
};

/// The grids and the run plan of `cfg` (the `[robustness]` section after the command
/// line's overrides), checked: what an unsharded run and `naohrl merge` both use. `env`
/// gives the course length when `cfg` does not.
pub fn grids_and_plan(
    cfg: &RobustnessConfig,
    seed: u64,
    env: EnvSpec<'_>,
) -> Result<(Vec<Grid>, RunPlan), RobustnessError> {
    cfg.validate()?;
    let grids = cfg.build_grids()?;
    let course = if cfg.course_length_m > 0.0 {
        cfg.course_length_m
    } else {
        course_length_m(env.sim, env.gait, env.task)
    };
    if course.is_nan() || course <= 0.0 {
        return Err(RobustnessError::Course(course));
    }
    let plan = RunPlan {
        root_seed: seed,
        rounds: cfg.rounds,
        max_steps_per_round: cfg.max_steps_per_round,
        course_length_m: course,
        end_margin_m: env.task.end_margin_m,
    };
    Ok((grids, plan))
}

/// A run's checked inputs: the grids, the plan and, per grid, its loaded controllers.
pub struct Prepared {
    pub grids: Vec<Grid>,
    pub plan: RunPlan,
    pub controllers: Vec<Vec<ControllerEntry>>,
}

/// Everything the user can get wrong, checked before any round runs: the grids and plan,
/// every controller of every grid (relative artifacts from `run_dir`), an environment.
pub fn prepare(
    cfg: &RobustnessConfig,
    seed: u64,
    env: EnvSpec<'_>,
    feedback: &FeedbackConfig,
    run_dir: &Path,
) -> Result<Prepared, RobustnessError> {
    let (grids, plan) = grids_and_plan(cfg, seed, env)?;
    let sources = Sources {
        run_dir,
        seed,
        feedback,
        task: env.task,
    };
    let controllers = resolve_controllers(cfg, &grids, &sources)?;
    env.make(grids[0].cells[0].platform)
        .map_err(RobustnessError::Task)?;
    Ok(Prepared {
        grids,
        plan,
        controllers,
    })
}

/// What [`evaluate`] reports as it goes.
pub trait Observer {
    /// One grid's progress.
    type Grid: GridObserver;
    /// A grid starts with `cells` (controller, cell) pairs to run in this share.
    fn grid_started(&mut self, grid: &Grid, cells: u64) -> Self::Grid;
    /// Unsharded only: a grid's results, already written.
    fn grid_written(&mut self, report: &GridReport<'_>);
}

/// One grid's progress, told from the pool's workers.
pub trait GridObserver: Sync {
    /// A (controller, cell) pair's rounds are all done.
    fn cell_done(&self);
    /// The grid's rounds are done, after `wall_time_s`.
    fn finished(self, wall_time_s: f64);
}

/// A grid written by an unsharded run.
pub struct GridReport<'a> {
    pub result: &'a GridResult,
    pub controllers: &'a [String],
    pub files: Vec<PathBuf>,
    pub wall_time_s: f64,
}

/// The `[task]` a round runs with. The paper's rounds start every oscillation at phase 0
/// (angle 0, rising) on exactly the cell's platform, whatever the training episodes do
/// (`task.platform_phase`, `task.platform_spread_deg`), and go on until the robot falls
/// or reaches the end: only `robustness.max_steps_per_round` cuts a round, not the
/// training episodes' `task.max_episode_s` (at 40 s it cut rounds of a slow, upright
/// walk on 4° uphill and 10° downhill short of the end: the walk takes 33–40 s on flat).
pub fn round_task(env: EnvSpec<'_>, plan: &RunPlan) -> TaskConfig {
    let dt_s = env.sim.control_dt_s();
    TaskConfig {
        platform_phase: PlatformPhase::Zero,
        platform_spread_deg: 0.0,
        // One control period beyond the step cap, so that the cap ends the round.
        max_episode_s: (plan.max_steps_per_round + 1) as f64 * dt_s,
        ..env.task.clone()
    }
}

/// A run: its checked inputs, where it writes, and the share it runs.
pub struct Evaluation<'a> {
    pub prepared: &'a Prepared,
    pub env: EnvSpec<'a>,
    /// `<run dir>/robustness/`.
    pub dir: &'a Path,
    pub shard: Option<ShardSpec>,
}

/// What a run leaves for its caller.
pub enum Evaluated {
    /// Unsharded: every grid is written (and was reported).
    Grids,
    /// A shard's rounds, for [`write_shard`].
    Shard(ShardRounds),
}

/// A shard's rounds, `(grid name, round)` in job order.
pub struct ShardRounds {
    pub shard: ShardSpec,
    pub rounds: Vec<(&'static str, RoundResult)>,
    /// Jobs of the whole (unsharded) run.
    pub items: usize,
    /// When the rounds started (the manifest's wall time runs to its writing).
    pub started: Instant,
}

/// Runs every grid of `run` on `pool`, one grid after the other. Unsharded, each grid is
/// summarised and written as soon as it is done, and a stale `shards/` is removed at the
/// end (superseded); sharded, only the shard's rounds run and are returned.
pub fn evaluate(
    run: &Evaluation<'_>,
    pool: &rayon::ThreadPool,
    observer: &mut impl Observer,
) -> Result<Evaluated, RobustnessError> {
    let Prepared {
        grids,
        plan,
        controllers,
    } = run.prepared;
    let task = round_task(run.env, plan);
    let env = EnvSpec {
        task: &task,
        ..run.env
    };
    let make_env = || {
        env.make(grids[0].cells[0].platform)
            .map_err(|e| e.to_string())
    };
    let started = Instant::now();
    let (mut first_job, mut shard_rounds) = (0, Vec::new());
    for (grid, controllers) in grids.iter().zip(controllers) {
        let jobs = controllers.len() * grid.cells.len() * plan.rounds;
        let wanted = |j: usize| run.shard.is_none_or(|s| s.owns(first_job + j));
        let total = (0..controllers.len() * grid.cells.len())
            .filter(|cell| (0..plan.rounds).any(|r| wanted(cell * plan.rounds + r)))
            .count() as u64;
        let progress = observer.grid_started(grid, total);
        let start = Instant::now();
        let on_cell = || progress.cell_done();
        let rounds = pool
            .install(|| run_grid_jobs(grid, controllers, plan, &make_env, &on_cell, &wanted))
            .map_err(|e| RobustnessError::Run {
                kind: grid.kind,
                source: Box::new(e),
            })?;
        first_job += jobs;
        let wall_time_s = start.elapsed().as_secs_f64();
        progress.finished(wall_time_s);
        if run.shard.is_some() {
            shard_rounds.extend(rounds.into_iter().map(|r| (grid.kind.name(), r)));
            continue;
        }
        let names: Vec<String> = controllers.iter().map(|c| c.name.clone()).collect();
        let result = grid_result(grid, &names, plan, rounds);
        let files = write_grid_outputs(run.dir, &result, &names)?;
        observer.grid_written(&GridReport {
            result: &result,
            controllers: &names,
            files,
            wall_time_s,
        });
    }
    match run.shard {
        Some(shard) => Ok(Evaluated::Shard(ShardRounds {
            shard,
            rounds: shard_rounds,
            items: first_job,
            started,
        })),
        None => {
            let _ = std::fs::remove_dir_all(run.dir.join(SHARDS_DIR)); // superseded
            Ok(Evaluated::Grids)
        }
    }
}

/// Writes a shard's rounds, then (last) its manifest, into
/// `<dir>/shards/shard-I-of-N/`; `config` and `config_hash` are the effective config's
/// (the caller's: it knows the whole config). Returns the shard's directory.
pub fn write_shard(
    dir: &Path,
    shard: &ShardRounds,
    config: String,
    config_hash: String,
) -> Result<PathBuf, RobustnessError> {
    let shard_dir = crate::shard::shard_dir(dir, shard.shard);
    crate::artifact::ensure_dir(&shard_dir)?;
    let list: Vec<_> = shard.rounds.iter().map(|(g, r)| (*g, r)).collect();
    write_rounds(&shard_dir.join(ROUNDS_FILE), &list)?;
    crate::shard::write_manifest(
        &shard_dir,
        &Manifest {
            format: MANIFEST_FORMAT.into(),
            command: "eval-robustness".into(),
            shard: shard.shard.index,
            shards: shard.shard.count,
            config_hash,
            config,
            stage: None,
            method: None,
            items: shard.items,
            items_done: list.len(),
            wall_time_s: shard.started.elapsed().as_secs_f64(),
        },
    )?;
    Ok(shard_dir)
}
