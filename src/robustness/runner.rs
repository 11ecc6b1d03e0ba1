//! Runs a grid: every (controller, cell, round) is one episode of the balance task from
//! [`crate::control::run_episode`], in parallel on the current rayon pool, each with its
//! own seed `derive_seed(root, [ROBUSTNESS, grid, cell, round])`. The seed does not
//! depend on the controller, so all controllers meet the same start positions and sensor
//! noise in a given cell and round (common random numbers); results are collected in job
//! order, so they do not depend on the thread count.
//!
//! Walking distance of a round (the definition; the paper instead resets a fallen
//! robot where it fell and lets it go on, but counts the distance only to that fall, too):
//! - the round ends in a fall: the distance walked from the start to the fall;
//! - the robot reaches the platform's end (its front toe within `task.end_margin_m` of the
//!   front edge, the environment's own rule): the full course length L;
//! - the step cap (`robustness.max_steps_per_round`; the training episodes' time limit
//!   does not apply, [`super::evaluate::round_task`]) cuts the round: the distance walked
//!   so far.
//!
//! The credited distance is clamped to [0, L] (a robot that slides backwards has walked 0).
//! The reset starts the robot at a random position x₀ ∈ [start_x_min_m, start_x_max_m]
//! (ankle midpoint from the rear edge), so the distance available to the end differs from
//! round to round. L, the "platform length" of the success rate, is therefore the course
//! every start leaves to the end: [`course_length_m`]. A round that reaches the end counts
//! exactly L whatever its start, and success rate = mean credited distance / L is 1 exactly
//! when every round reaches the end.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use crate::control::{run_episode, ControlError, Controller};
use crate::seeding::{derive_seed, stream};
use crate::sim::config::{GaitConfig, SimConfig};
use crate::task::config::TaskConfig;
use crate::task::BalanceEnv;

use super::grid::{Cell, Grid};
use super::stats::{summarise, CellSummary};
use super::RobustnessError;

/// How far the sole's front edge lies ahead of the ankle (m): the value that
/// `World::front_toe_along_platform_m` adds to the ankle's position.
pub const TOE_AHEAD_OF_ANKLE_M: f64 = 0.105;

/// The course length L (m): from the farthest start position to the finish line, where
/// the front toe is `task.end_margin_m` from the front edge, less half a step (in double
/// support the front ankle is up to half a step ahead of the ankles' midpoint, which is
/// what the distance measures):
/// L = platform_length − start_x_max − end_margin − toe_ahead_of_ankle − step_length / 2
/// (1.645 m with the default config).
pub fn course_length_m(sim: &SimConfig, gait: &GaitConfig, task: &TaskConfig) -> f64 {
    sim.platform_length_m
        - sim.start_x_max_m
        - task.end_margin_m
        - TOE_AHEAD_OF_ANKLE_M
        - 0.5 * gait.step_length_m
}

/// How a round ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RoundEnd {
    Fall,
    EndOfPlatform,
    /// The step cap.
    Limit,
}

impl RoundEnd {
    pub fn name(self) -> &'static str {
        match self {
            RoundEnd::Fall => "fall",
            RoundEnd::EndOfPlatform => "end-of-platform",
            RoundEnd::Limit => "limit",
        }
    }
}

/// One round's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundResult {
    pub controller_index: usize,
    pub cell_index: usize,
    pub round: usize,
    pub seed: u64,
    pub steps: usize,
    pub end: RoundEnd,
    /// Distance of the ankles' midpoint from its start (m, signed), as the env measured it.
    pub walked_m: f64,
    /// The credited walking distance (m, in [0, L]): see the module doc.
    pub distance_m: f64,
}

impl RoundResult {
    /// The CSV fields both rounds files end with: round, seed, steps, end, walked_m,
    /// distance_m (shortest round-trip form, so the shards' file reads back bit for bit).
    pub fn csv_tail(&self) -> String {
        format!(
            "{},{},{},{},{},{}",
            self.round,
            self.seed,
            self.steps,
            self.end.name(),
            self.walked_m,
            self.distance_m
        )
    }
}

/// A controller to evaluate: its name and a factory giving a fresh instance per round (so
/// that an online learner starts every round from its trained state).
pub struct ControllerEntry {
    pub name: String,
    #[allow(clippy::type_complexity)]
    pub make: Box<dyn Fn() -> Result<Box<dyn Controller>, ControlError> + Sync>,
}

/// What a grid run needs besides the grid and the controllers.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    pub root_seed: u64,
    pub rounds: usize,
    pub max_steps_per_round: usize,
    pub course_length_m: f64,
    /// `task.end_margin_m`: the finish line's distance from the front edge (m).
    pub end_margin_m: f64,
}

/// One (controller, cell) result.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    pub controller: String,
    pub cell_index: usize,
    pub cell: Cell,
    pub summary: CellSummary,
}

/// A grid's results: per (controller, cell) in controller-major order, and every round.
#[derive(Debug, Clone, PartialEq)]
pub struct GridResult {
    pub grid: Grid,
    pub course_length_m: f64,
    pub cells: Vec<CellResult>,
    pub rounds: Vec<RoundResult>,
}

/// Seed of a round.
pub fn round_seed(root: u64, grid: &Grid, cell_index: usize, round: usize) -> u64 {
    derive_seed(
        root,
        &[
            stream::ROBUSTNESS,
            grid.kind.seed_index(),
            cell_index as u64,
            round as u64,
        ],
    )
}

/// Runs one round on `env` (whose platform is set here).
fn run_round(
    env: &mut BalanceEnv,
    controller: &ControllerEntry,
    cell: &Cell,
    plan: &RunPlan,
    seed: u64,
) -> Result<(usize, RoundEnd, f64), RobustnessError> {
    env.set_platform(cell.platform);
    let mut instance = (controller.make)()?;
    let stats = run_episode(
        env,
        instance.as_mut(),
        seed,
        plan.max_steps_per_round,
        &mut (),
    )?;
    let world = env.world();
    let at_end =
        world.front_toe_along_platform_m() >= world.platform_length_m() - plan.end_margin_m;
    let end = if stats.fell {
        RoundEnd::Fall
    } else if at_end {
        RoundEnd::EndOfPlatform
    } else {
        RoundEnd::Limit
    };
    if !stats.distance_m.is_finite() {
        return Err(RobustnessError::Env(format!(
            "round with seed {seed} on {}: non-finite distance",
            cell.platform
        )));
    }
    Ok((stats.steps, end, stats.distance_m))
}

/// Runs every (controller, cell, round) of `grid` in the current rayon pool; `make_env`
/// builds one environment per worker (reused across rounds: `reset` rebuilds the world
/// from the seed). `on_cell_done` is called once per finished (controller, cell).
pub fn run_grid(
    grid: &Grid,
    controllers: &[ControllerEntry],
    plan: &RunPlan,
    make_env: &(dyn Fn() -> Result<BalanceEnv, String> + Sync),
    on_cell_done: &(dyn Fn() + Sync),
) -> Result<GridResult, RobustnessError> {
    let rounds = run_grid_jobs(grid, controllers, plan, make_env, on_cell_done, &|_| true)?;
    let names: Vec<String> = controllers.iter().map(|c| c.name.clone()).collect();
    Ok(grid_result(grid, &names, plan, rounds))
}

/// Runs the jobs of `grid` that `wanted` accepts (a shard's share, [`crate::shard`]): job
/// j is (controller c, cell k, round r) with j = (c · cells + k) · rounds + r. Returns
/// their rounds in job order; `on_cell_done` is called once per (controller, cell) whose
/// wanted rounds are all done.
pub fn run_grid_jobs(
    grid: &Grid,
    controllers: &[ControllerEntry],
    plan: &RunPlan,
    make_env: &(dyn Fn() -> Result<BalanceEnv, String> + Sync),
    on_cell_done: &(dyn Fn() + Sync),
    wanted: &(dyn Fn(usize) -> bool + Sync),
) -> Result<Vec<RoundResult>, RobustnessError> {
    if plan.rounds == 0 || plan.max_steps_per_round == 0 {
        return Err(RobustnessError::Grid(
            "rounds and max_steps_per_round must be at least 1".into(),
        ));
    }
    if !(plan.course_length_m.is_finite() && plan.course_length_m > 0.0) {
        return Err(RobustnessError::Grid(format!(
            "the course length {} m is not positive: the platform is too short for the start \
             range, end margin and foot (sim.platform_length_m, sim.start_x_max_m, \
             task.end_margin_m)",
            plan.course_length_m
        )));
    }
    let n_cells = grid.cells.len();
    let jobs: Vec<(usize, usize, usize)> = (0..controllers.len())
        .flat_map(|c| (0..n_cells).flat_map(move |k| (0..plan.rounds).map(move |r| (c, k, r))))
        .enumerate()
        .filter(|&(j, _)| wanted(j))
        .map(|(_, job)| job)
        .collect();
    let remaining: Vec<AtomicUsize> = (0..controllers.len() * n_cells)
        .map(|_| AtomicUsize::new(0))
        .collect();
    for &(c, k, _) in &jobs {
        remaining[c * n_cells + k].fetch_add(1, Ordering::Relaxed);
    }
    let outcomes: Vec<Result<RoundResult, RobustnessError>> = jobs
        .par_iter()
        .map_init(make_env, |env, &(c, k, r)| {
            let env = env.as_mut().map_err(|e| RobustnessError::Env(e.clone()))?;
            let seed = round_seed(plan.root_seed, grid, k, r);
            let (steps, end, walked_m) =
                run_round(env, &controllers[c], &grid.cells[k], plan, seed)?;
            if remaining[c * n_cells + k].fetch_sub(1, Ordering::Relaxed) == 1 {
                on_cell_done();
            }
            let distance_m = match end {
                RoundEnd::EndOfPlatform => plan.course_length_m,
                _ => walked_m.clamp(0.0, plan.course_length_m),
            };
            Ok(RoundResult {
                controller_index: c,
                cell_index: k,
                round: r,
                seed,
                steps,
                end,
                walked_m,
                distance_m,
            })
        })
        .collect();
    outcomes.into_iter().collect()
}

/// A grid's result from all of its rounds in job order (every controller × cell × round
/// exactly once): each (controller, cell) summarised from its rounds.
pub fn grid_result(
    grid: &Grid,
    controller_names: &[String],
    plan: &RunPlan,
    rounds: Vec<RoundResult>,
) -> GridResult {
    let cells = rounds
        .chunks(plan.rounds)
        .map(|chunk| {
            let (c, k) = (chunk[0].controller_index, chunk[0].cell_index);
            let distances: Vec<f64> = chunk.iter().map(|r| r.distance_m).collect();
            let falls = chunk.iter().filter(|r| r.end == RoundEnd::Fall).count();
            let completed = chunk
                .iter()
                .filter(|r| r.end == RoundEnd::EndOfPlatform)
                .count();
            CellResult {
                controller: controller_names[c].clone(),
                cell_index: k,
                cell: grid.cells[k],
                summary: summarise(&distances, plan.course_length_m, falls, completed),
            }
        })
        .collect();
    GridResult {
        grid: grid.clone(),
        course_length_m: plan.course_length_m,
        cells,
        rounds,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::LoadedController;
    use crate::robustness::{GridKind, RobustnessConfig};
    use crate::task::EnvSpec;

    /// Two uphill cells, two rounds, 60 control steps a round, with the gait alone.
    fn setup() -> (Grid, Vec<ControllerEntry>, RunPlan) {
        let cfg = RobustnessConfig {
            uphill_angles_deg: vec![0.0, 10.0],
            ..RobustnessConfig::default()
        };
        let grid = Grid::build(GridKind::Uphill, &cfg).unwrap();
        let loaded = LoadedController::Nominal;
        let controllers = vec![ControllerEntry {
            name: "nominal".into(),
            make: Box::new(move || Ok(loaded.instantiate())),
        }];
        let plan = RunPlan {
            root_seed: 5,
            rounds: 2,
            max_steps_per_round: 60,
            course_length_m: 1.645,
            end_margin_m: 0.02,
        };
        (grid, controllers, plan)
    }

    fn rounds(
        threads: usize,
        task: &TaskConfig,
        wanted: &(dyn Fn(usize) -> bool + Sync),
    ) -> Vec<RoundResult> {
        let (grid, controllers, plan) = setup();
        let (sim, gait) = (SimConfig::default(), GaitConfig::default());
        let env = EnvSpec {
            sim: &sim,
            gait: &gait,
            task,
        };
        let make_env = || env.make(grid.cells[0].platform).map_err(|e| e.to_string());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run_grid_jobs(&grid, &controllers, &plan, &make_env, &|| {}, wanted))
            .unwrap()
    }

    #[test]
    fn a_round_is_determined_by_its_seed_whatever_the_threads_or_the_other_rounds() {
        let (grid, _, plan) = setup();
        let task = crate::robustness::evaluate::round_task(
            EnvSpec {
                sim: &SimConfig::default(),
                gait: &GaitConfig::default(),
                task: &TaskConfig::default(),
            },
            &plan,
        );
        let one = rounds(1, &task, &|_| true);
        let two = rounds(2, &task, &|_| true);
        assert_eq!(one, two, "one thread against two");
        // Job 3 (cell 1, round 1) alone, on a fresh environment: the same round.
        let alone = rounds(1, &task, &|j| j == 3);
        assert_eq!(alone, vec![one[3].clone()]);
        assert_eq!(one[3].seed, round_seed(plan.root_seed, &grid, 1, 1));
        // Every round has its own seed and its own walk.
        assert_ne!(one[0].seed, one[1].seed);
        assert_ne!(one[0].walked_m, one[1].walked_m);
    }

    #[test]
    fn only_the_step_cap_ends_a_round_not_the_training_time_limit() {
        let (_, _, plan) = setup();
        // Training episodes of 0.5 s (25 control steps) against rounds of 60 steps.
        let short = TaskConfig {
            max_episode_s: 0.5,
            ..TaskConfig::default()
        };
        let task = crate::robustness::evaluate::round_task(
            EnvSpec {
                sim: &SimConfig::default(),
                gait: &GaitConfig::default(),
                task: &short,
            },
            &plan,
        );
        for r in rounds(1, &task, &|_| true) {
            assert_eq!((r.steps, r.end), (60, RoundEnd::Limit), "{r:?}");
        }
    }
}
