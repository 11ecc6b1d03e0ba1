//! naohrl collect: the collection loop with a fake environment (round trip, thread-count
//! independence, bad input), and the command's input checks.

use std::path::Path;

use naohrl::collect::run::{collect_dataset, CollectError, CollectSummary};
use naohrl::collect::CollectConfig;
use naohrl::dataset::{read_dataset, read_transitions, DatasetError, DatasetMeta};
use naohrl::env::check_action;
use naohrl::rl::{Env, EnvError, Step};
use naohrl::seeding::{derive_seed, stream};
use naohrl::task::layout::{Foot, StepInfo, SupportPhase, ACTION_BOUND_RAD, ACTION_DIM, STATE_DIM};
use rand::{RngExt, SeedableRng};

use crate::util::TestDir;

/// A deterministic stand-in for the balance task: joints integrate the action plus noise,
/// the CoP is a noisy linear function of the joints and falls past 3 cm; the environment
/// itself cuts some episodes (end of the platform) after 25 steps.
struct FakeEnv {
    rng: rand_chacha::ChaCha8Rng,
    state: Vec<f64>,
    time_s: f64,
    steps: u32,
    cut_at: u32,
    over: bool,
    /// Fail with a simulation error at these (episode seed, step), to test interruptions.
    fail_at: Vec<(u64, u32)>,
    seed: u64,
}

impl FakeEnv {
    fn new() -> FakeEnv {
        FakeEnv {
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(0),
            state: vec![0.0; STATE_DIM],
            time_s: 0.0,
            steps: 0,
            cut_at: u32::MAX,
            over: true,
            fail_at: Vec::new(),
            seed: 0,
        }
    }
}

impl Env for FakeEnv {
    type Info = StepInfo;

    fn observation_dim(&self) -> usize {
        STATE_DIM
    }
    fn action_dim(&self) -> usize {
        ACTION_DIM
    }
    fn action_bound(&self) -> f64 {
        ACTION_BOUND_RAD
    }
    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        self.seed = seed;
        self.state = (0..STATE_DIM)
            .map(|_| self.rng.random_range(-0.01..0.01))
            .collect();
        self.time_s = 0.0;
        self.steps = 0;
        self.cut_at = if self.rng.random::<f64>() < 0.3 {
            25
        } else {
            u32::MAX
        };
        self.over = false;
        self.state.clone()
    }
    fn observation(&self) -> Vec<f64> {
        self.state.clone()
    }
    fn last_info(&self) -> StepInfo {
        StepInfo {
            time_s: self.time_s,
            phase: SupportPhase::Double,
            support_foot: Foot::Left,
            measured_cop_m: [self.state[0], self.state[1]],
            desired_cop_m: [0.0, 0.0],
            cop_error_m: self.state[0].hypot(self.state[1]),
            swing_load_fraction: 0.0,
            physical_single_support: false,
            distance_m: 0.0,
            platform_pitch_rad: 0.0,
            platform_roll_rad: 0.0,
            fell: false,
            gait_cycle_phase: 0.0,
            offset_rad: [0.0; 10],
            cop_error_sum_m: [0.0; 2],
            sensed_tilt_rad: [0.0; 2],
            heading_rad: 0.0,
        }
    }
    fn step(&mut self, action: &[f64]) -> Result<Step<StepInfo>, EnvError> {
        check_action(action, ACTION_DIM)?;
        if self.over {
            return Err(EnvError::EpisodeOver);
        }
        if self.fail_at.contains(&(self.seed, self.steps)) {
            return Err(EnvError::Simulation("fake blow-up".into()));
        }
        for (j, a) in action.iter().enumerate() {
            self.state[2 + j] += a + self.rng.random_range(-0.005..0.005);
        }
        let lean: f64 = self.state[2..7].iter().sum::<f64>() - self.state[7..].iter().sum::<f64>();
        self.state[0] = 0.02 * lean + self.rng.random_range(-0.002..0.002);
        self.state[1] = 0.01 * self.state[6] + self.rng.random_range(-0.002..0.002);
        self.time_s += 0.02;
        self.steps += 1;
        let fell = self.state[0].abs() > 0.03;
        let truncated = !fell && self.steps >= self.cut_at;
        self.over = fell || truncated;
        let cop_error_m = self.state[0].hypot(self.state[1]);
        Ok(Step {
            observation: self.state.clone(),
            reward: if fell {
                -10.0
            } else {
                (-cop_error_m * 100.0).exp()
            },
            terminated: fell,
            truncated,
            info: StepInfo {
                time_s: self.time_s,
                phase: if self.steps % 4 < 2 {
                    SupportPhase::Double
                } else {
                    SupportPhase::Single
                },
                support_foot: if (self.steps / 4) % 2 == 0 {
                    Foot::Left
                } else {
                    Foot::Right
                },
                measured_cop_m: [self.state[0], self.state[1]],
                desired_cop_m: [0.0, 0.0],
                cop_error_m,
                swing_load_fraction: 0.0,
                physical_single_support: self.steps % 4 >= 2,
                distance_m: 0.01 * f64::from(self.steps),
                platform_pitch_rad: 0.1 * (self.time_s).sin(),
                platform_roll_rad: 0.0,
                fell,
                gait_cycle_phase: 0.0,
                offset_rad: [0.0; 10],
                cop_error_sum_m: [0.0; 2],
                sensed_tilt_rad: [0.0; 2],
                heading_rad: 0.0,
            },
        })
    }
}

/// What a test collects: the root seed and the `[collect]` section.
struct CollectPlan {
    root_seed: u64,
    collect: CollectConfig,
}

impl std::ops::Deref for CollectPlan {
    type Target = CollectConfig;
    fn deref(&self) -> &CollectConfig {
        &self.collect
    }
}

fn plan(seed: u64, episodes: usize) -> CollectPlan {
    CollectPlan {
        root_seed: seed,
        collect: CollectConfig {
            episodes,
            steps_per_episode: 40,
            action_levels: 11,
            action_range_rad: 0.1,
            ..CollectConfig::default()
        },
    }
}

fn meta(plan: &CollectPlan) -> DatasetMeta {
    DatasetMeta::current(
        plan.root_seed,
        "uphill",
        "pitch:7",
        "name = \"test\"\n",
        plan.action_levels,
        plan.episodes,
        plan.steps_per_episode,
    )
}

fn collect_with(
    threads: usize,
    plan: &CollectPlan,
    path: &Path,
    make_env: impl Fn() -> Result<FakeEnv, std::io::Error> + Sync,
) -> Result<CollectSummary, CollectError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        collect_dataset(
            |_stage| make_env(),
            plan.root_seed,
            &plan.collect,
            None,
            &meta(plan),
            path,
            &|_| {},
        )
    })
}

fn collect(threads: usize, plan: &CollectPlan, path: &Path) -> CollectSummary {
    collect_with(threads, plan, path, || Ok(FakeEnv::new())).unwrap()
}

#[test]
fn a_held_action_repeats_for_its_steps_then_a_new_one_is_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let (held, fresh) = (dir.path().join("held.mcap"), dir.path().join("fresh.mcap"));
    let mut p = plan(3, 6);
    p.collect.action_hold_steps = 4;
    collect(1, &p, &held);
    collect(1, &plan(3, 6), &fresh);
    let (h, f) = (
        read_transitions(&held).unwrap(),
        read_transitions(&fresh).unwrap(),
    );
    let ad = h.action_dim;
    let (mut repeats, mut redraws) = (0, 0);
    for i in 1..h.len() {
        if h.episode[i] != h.episode[i - 1] {
            continue;
        }
        let same = h.action(i) == h.action(i - 1);
        if h.step[i] % 4 == 0 {
            redraws += usize::from(!same);
        } else {
            assert!(
                same,
                "step {} of episode {} changed its action",
                h.step[i], h.episode[i]
            );
            repeats += 1;
        }
    }
    assert!(
        repeats > 10 && redraws > 2,
        "{repeats} repeats, {redraws} redraws"
    );
    // Holding draws fewer actions from the same stream: the first action is the same.
    assert_eq!(h.action(0)[..ad], f.action(0)[..ad]);
    assert_ne!(h.action(1), f.action(1));
}

#[test]
fn a_tiny_collect_reads_back_exactly_what_the_environment_produced() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dataset.mcap");
    let plan = plan(11, 10);
    let summary = collect(2, &plan, &path);
    let d = read_dataset(&path).unwrap();
    assert_eq!(d.meta, meta(&plan));
    let t = d.transitions;
    assert_eq!(t.len() as u64, summary.transitions);
    assert_eq!(summary.episodes, 10);
    assert!(summary.falls > 0 && summary.truncations > 0, "{summary:?}");
    let levels = naohrl::collect::run::action_levels(11, ACTION_BOUND_RAD);

    // Replay every episode on a fresh environment with the recorded actions: the recorded
    // states, rewards and infos must be exactly what it produces.
    let mut i = 0;
    for episode in 0..plan.episodes as u32 {
        let mut env = FakeEnv::new();
        let mut s = env.reset(derive_seed(
            plan.root_seed,
            &[stream::COLLECT, u64::from(episode)],
        ));
        let mut step = 0;
        loop {
            assert_eq!((t.episode[i], t.step[i]), (episode, step), "row {i}");
            assert_eq!(t.state(i), &s[..], "row {i}");
            assert!(t.action(i).iter().all(|a| levels.contains(a)), "row {i}");
            let out = env.step(t.action(i)).unwrap();
            assert_eq!(t.next_state(i), &out.observation[..], "row {i}");
            assert_eq!(t.rewards[i].to_bits(), out.reward.to_bits(), "row {i}");
            assert_eq!(t.time_s[i].to_bits(), out.info.time_s.to_bits());
            assert_eq!(
                t.platform_pitch_rad[i].to_bits(),
                out.info.platform_pitch_rad.to_bits()
            );
            assert_eq!(t.support_foot[i], out.info.support_foot);
            assert_eq!(t.terminated[i], out.terminated, "row {i}");
            let at_limit = step as usize + 1 == plan.steps_per_episode;
            assert_eq!(
                t.truncated[i],
                !out.terminated && (out.truncated || at_limit)
            );
            s = out.observation;
            i += 1;
            step += 1;
            if t.terminated[i - 1] || t.truncated[i - 1] {
                break;
            }
        }
        assert_eq!(summary.episode_lengths[episode as usize], step);
    }
    assert_eq!(i, t.len(), "rows after the last episode");
    assert_eq!(summary.falls, t.terminated.iter().filter(|&&x| x).count());
    // The ranges in the summary are those of the data.
    let min0 = (0..t.len())
        .map(|i| t.state(i)[0].min(t.next_state(i)[0]))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(summary.state_min[0], min0);
}

#[test]
fn one_and_two_threads_write_byte_identical_datasets() {
    let dir = tempfile::tempdir().unwrap();
    let (one, two, other) = (
        dir.path().join("one.mcap"),
        dir.path().join("two.mcap"),
        dir.path().join("other.mcap"),
    );
    // More episodes than one batch, so batches and work splitting both differ.
    let p = plan(5, 40);
    let s1 = collect(1, &p, &one);
    let s2 = collect(2, &p, &two);
    assert_eq!(s1, s2);
    let (b1, b2) = (std::fs::read(&one).unwrap(), std::fs::read(&two).unwrap());
    assert!(b1 == b2, "datasets differ between 1 and 2 threads");
    let three = dir.path().join("three.mcap");
    collect(3, &p, &three);
    assert!(
        std::fs::read(&three).unwrap() == b1,
        "datasets differ between 1 and 3 threads"
    );
    collect(2, &plan(6, 40), &other);
    assert!(
        std::fs::read(&other).unwrap() != b1,
        "the seed changes nothing"
    );
}

#[test]
fn bad_collect_inputs_fail_clearly_and_leave_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dataset.mcap");
    let err = collect_with(1, &plan(1, 0), &path, || Ok(FakeEnv::new())).unwrap_err();
    assert!(matches!(err, CollectError::NoEpisodes), "{err}");
    assert!(err.to_string().contains("collect.episodes"), "{err}");

    // A run directory that cannot exist (its parent is a file).
    let file = dir.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let err = collect_with(1, &plan(1, 2), &file.join("dataset.mcap"), || {
        Ok(FakeEnv::new())
    })
    .unwrap_err();
    assert!(err.to_string().contains("a-file"), "{err}");

    let err = collect_with(1, &plan(1, 2), &path, || {
        Err(std::io::Error::other("no robot"))
    })
    .unwrap_err();
    assert!(err.to_string().contains("no robot"), "{err}");

    // Simulation errors in episodes 3 and 5 stop the collect, whatever the thread count
    // the error reported is episode 3's, and no dataset or temporary file is left.
    let fail_at = vec![
        (derive_seed(1, &[stream::COLLECT, 5]), 0),
        (derive_seed(1, &[stream::COLLECT, 3]), 2),
    ];
    for threads in [1, 2] {
        let err = collect_with(threads, &plan(1, 8), &path, || {
            let mut env = FakeEnv::new();
            env.fail_at = fail_at.clone();
            Ok(env)
        })
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("episode 3, step 2") && err.contains("fake blow-up"),
            "{threads} threads: {err}"
        );
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "only a-file remains"
    );
}

#[test]
fn a_truncated_collected_dataset_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dataset.mcap");
    collect(1, &plan(2, 3), &path);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let err = read_transitions(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("truncated"), "{err}");
}

#[test]
fn the_command_rejects_bad_input_with_exit_2_and_a_message() {
    let t = TestDir::new();
    let cases: [(&[&str], &str); 4] = [
        (&["collect", "--episodes", "0"], "collect.episodes"),
        (
            &["--set", "collect.episodes=0", "collect"],
            "collect.episodes",
        ),
        (&["collect", "--stage", "sideways"], "sideways"),
        (&["--set", "collect.stage=sideways", "collect"], "sideways"),
    ];
    for (args, needle) in cases {
        let out = t.naohrl(args);
        assert_eq!(out.status, 2, "{args:?}: {}", out.stderr);
        assert!(out.stderr.contains(needle), "{args:?}: {}", out.stderr);
        assert!(!out.stderr.contains("panicked"), "{args:?}: {}", out.stderr);
        assert!(out.stdout.is_empty(), "{args:?}: {}", out.stdout);
    }
    t.write("a-file", "x");
    let out = t.naohrl(&["--run-dir", "a-file/run", "collect", "--episodes", "1"]);
    assert_eq!(out.status, 1, "{}", out.stderr);
    assert!(out.stderr.contains("a-file/run"), "{}", out.stderr);
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
}
