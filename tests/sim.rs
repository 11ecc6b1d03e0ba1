//! The simulator: model, statics, sensors, falls, gait, platform motion, determinism, and
//! the `rollout` / `bench sim` commands' handling of bad input.

use naohrl::sim::config::{GaitConfig, SimConfig};
use naohrl::sim::gait::NominalGait;
use naohrl::sim::model::RobotModel;
use naohrl::sim::world::World;
use naohrl::sim::PlatformSpec;
use naohrl::task::Foot;

/// Physics steps in `seconds` at the default rate.
fn steps_in(seconds: f64) -> usize {
    (seconds * SimConfig::default().physics_hz).round() as usize
}

fn standing_world(spec: &str) -> (World, [f64; 10]) {
    let sim = SimConfig::default();
    let model = RobotModel::nao().unwrap();
    let gait = NominalGait::new(&GaitConfig::default()).unwrap();
    let q = gait.sample(0.0).unwrap().q;
    let spec: PlatformSpec = spec.parse().unwrap();
    (World::new(&model, &sim, spec, 0.5, &q).unwrap(), q)
}

#[test]
fn the_model_has_the_nao_mass_and_the_ten_published_joint_limits() {
    let model = RobotModel::nao().unwrap();
    assert!(
        (5.2..=5.4).contains(&model.total_mass_kg),
        "{}",
        model.total_mass_kg
    );
    // The NAO H25 V5 joint limits (assets/gen_nao_urdf.py), in JOINT_NAMES order.
    let limits = [
        (-0.379435, 0.79046),
        (-1.53589, 0.48398),
        (-0.0923279, 2.11255),
        (-1.18944, 0.922581),
        (-0.397761, 0.768992),
        (-0.79046, 0.379435),
        (-1.53589, 0.48398),
        (-0.0923279, 2.11255),
        (-1.1863, 0.932006),
        (-0.768992, 0.397761),
    ];
    assert_eq!(model.joints.len(), 10);
    for (j, (lo, hi)) in model.joints.iter().zip(limits) {
        assert_eq!((j.lower_rad, j.upper_rad), (lo, hi), "{}", j.name);
        assert!(j.effort_nm > 3.0 && j.effort_nm < 3.4, "{}", j.name);
    }
}

#[test]
fn standing_on_flat_the_fsrs_carry_the_weight_and_the_cop_is_under_the_feet() {
    let (mut world, q) = standing_world("flat");
    let weight = world.total_mass_kg() * 9.81;
    let mut worst = 0.0f64;
    for i in 0..steps_in(5.5) {
        world.step(&q);
        if i >= steps_in(0.5) {
            let f = world.total_normal_force_n();
            worst = worst.max((f - weight).abs() / weight);
            let r = world.fsr_readings();
            let [x, y] = naohrl::sim::cop::measured_cop(
                Foot::Left,
                &r[0],
                &r[1],
                world.foot_offset(Foot::Left, Foot::Right),
            )
            .unwrap();
            // Support polygon of the two soles, in the left ankle frame: soles reach from
            // 0.055 m behind to 0.105 m ahead of the ankles; the outer edges are 0.049 m
            // outside each ankle, the right ankle 0.1 m to the right.
            assert!((-0.055..0.105).contains(&x), "CoP x {x}");
            assert!((-0.149..0.049).contains(&y), "CoP y {y}");
        }
    }
    assert!(worst < 0.03, "FSR sum off by {:.2}%", 100.0 * worst);
    assert!(world.fall().is_none());
}

#[test]
fn standing_on_a_7_degree_slope_the_normal_force_is_mg_cos7_and_the_feet_do_not_slide() {
    let (mut world, q) = standing_world("pitch:7");
    let normal = world.total_mass_kg() * 9.81 * 7f64.to_radians().cos();
    for _ in 0..steps_in(0.5) {
        world.step(&q);
    }
    let start = [
        world.foot_in_platform(Foot::Left),
        world.foot_in_platform(Foot::Right),
    ];
    let mut worst = 0.0f64;
    for _ in 0..steps_in(5.0) {
        world.step(&q);
        worst = worst.max((world.total_normal_force_n() - normal).abs() / normal);
    }
    assert!(worst < 0.03, "normal force off by {:.2}%", 100.0 * worst);
    for (f, foot) in [Foot::Left, Foot::Right].into_iter().enumerate() {
        let now = world.foot_in_platform(foot);
        let slide = ((now[0] - start[f][0]).powi(2) + (now[1] - start[f][1]).powi(2)).sqrt();
        assert!(slide < 0.005, "{foot:?} slid {slide} m");
    }
    assert!(world.fall().is_none());
}

#[test]
fn with_the_servos_off_the_robot_collapses_and_the_fall_is_reported_within_2_s() {
    let (mut world, q) = standing_world("flat");
    world.set_servos(false);
    let mut fell_at = None;
    for _ in 0..steps_in(2.0) {
        world.step(&q);
        if world.fall().is_some() {
            fell_at = Some(world.time_s());
            break;
        }
    }
    assert!(fell_at.is_some(), "no fall reported in 2 s");
    // With the servos on, the same 2 s are no fall.
    let (mut world, q) = standing_world("flat");
    for _ in 0..steps_in(2.0) {
        world.step(&q);
    }
    assert!(world.fall().is_none());
}

#[test]
fn the_platform_follows_the_commanded_sinusoid_within_a_tenth_of_a_degree() {
    for spec in [
        "sine-pitch:7@0.25",
        "sine-roll:5@0.1",
        "sine-both:7@0.25,5@0.1",
    ] {
        let (mut world, q) = standing_world(spec);
        let mut worst = 0.0f64;
        let mut peak = 0.0f64;
        for _ in 0..steps_in(4.0) {
            world.step(&q);
            let (pitch, roll) = world.platform_angles_rad();
            let (want_pitch, want_roll) = world.commanded_platform_angles_rad();
            worst = worst
                .max((pitch - want_pitch).abs())
                .max((roll - want_roll).abs());
            peak = peak.max(pitch.abs()).max(roll.abs());
        }
        assert!(
            worst.to_degrees() < 0.1,
            "{spec}: {} deg",
            worst.to_degrees()
        );
        assert!(peak.to_degrees() > 4.9, "{spec}: the platform did not move");
    }
}

use naohrl::rl::Env;
use naohrl::sim::config::SimConfig as Sim;
use naohrl::task::config::TaskConfig;
use naohrl::task::BalanceEnv;

fn env(spec: &str) -> BalanceEnv {
    BalanceEnv::new(
        &Sim::default(),
        &GaitConfig::default(),
        &TaskConfig::default(),
        spec.parse().unwrap(),
    )
    .unwrap()
}

/// Runs the nominal gait (zero action) for one episode: (distance, fell, steps).
fn nominal_episode(env: &mut BalanceEnv, seed: u64) -> (f64, bool, usize) {
    env.reset(seed);
    let zero = [0.0; 10];
    let mut steps = 0;
    loop {
        let step = env.step(&zero).unwrap();
        steps += 1;
        assert!(step.observation.iter().all(|v| v.is_finite()));
        if step.done() {
            return (step.info.distance_m, step.terminated, steps);
        }
    }
}

#[test]
fn the_nominal_gait_walks_1_5_m_on_flat_with_noise_for_3_seeds() {
    let mut env = env("flat");
    for seed in [1, 2, 3] {
        let (distance, fell, _) = nominal_episode(&mut env, seed);
        assert!(!fell, "seed {seed}: fell after {distance:.3} m");
        assert!(distance >= 1.5, "seed {seed}: only {distance:.3} m");
    }
}

#[test]
fn the_nominal_gait_fails_on_a_20_degree_slope() {
    let mut env = env("pitch:20");
    let (distance, fell, _) = nominal_episode(&mut env, 1);
    assert!(fell || distance < 0.5, "walked {distance:.3} m");
}

#[test]
fn the_same_seed_gives_bit_identical_trajectories() {
    let run = |seed: u64| {
        let mut env = env("sine-pitch:7@0.25");
        let mut trace: Vec<u64> = env.reset(seed).iter().map(|v| v.to_bits()).collect();
        for i in 0..150 {
            let a: Vec<f64> = (0..10).map(|k| 0.05 * ((i * 7 + k) as f64).sin()).collect();
            let step = env.step(&a).unwrap();
            trace.extend(step.observation.iter().map(|v| v.to_bits()));
            trace.push(step.reward.to_bits());
            if step.done() {
                break;
            }
        }
        trace
    };
    let a = run(7);
    assert_eq!(a, run(7));
    assert_ne!(
        a,
        run(8),
        "a different seed changes the noise and the start"
    );
}

use crate::util::TestDir;

#[test]
fn rollout_reports_json_episodes_and_records_a_readable_mcap() {
    let t = TestDir::new();
    // A short time limit keeps this quick; the gait itself is tested above.
    let out = t.naohrl(&[
        "--json",
        "--set",
        "task.max_episode_s=2",
        "rollout",
        "--platform",
        "sine-pitch:7@0.25",
        "--episodes",
        "2",
        "--record",
        "ep.mcap",
    ]);
    assert_eq!(out.status, 0, "{}", out.stderr);
    let lines: Vec<serde_json::Value> = out
        .stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{}", out.stdout);
    for episode in &lines[..2] {
        assert!(episode["distance_m"].as_f64().unwrap().is_finite());
        assert!(episode["end"].is_string());
    }
    assert_eq!(lines[2]["summary"], true);
    assert_eq!(lines[2]["episodes"], 2);
    let bytes = std::fs::read(t.join("ep.mcap")).unwrap();
    let topics: std::collections::BTreeSet<String> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().channel.topic.clone())
        .collect();
    assert!(
        topics.contains("/tf") && topics.contains("/fsr"),
        "{topics:?}"
    );
}

#[test]
fn bad_simulator_inputs_exit_2_with_a_message_naming_the_problem() {
    let t = TestDir::new();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--set", "sim.bogus=1", "rollout"], "bogus"),
        (
            vec!["--set", "sim.physics_hz=\"fast\"", "rollout"],
            "physics_hz",
        ),
        (
            vec!["--set", "sim.physics_hz=-5", "rollout"],
            "sim.physics_hz",
        ),
        (vec!["--set", "gait.step_length_m=0.5", "rollout"], "gait"),
        (vec!["rollout", "--platform", "pitch:abc"], "pitch:abc"),
        (
            vec!["rollout", "--platform", "sine-pitch:7"],
            "sine-pitch:7",
        ),
        (vec!["--set", "sim.urdf=nao.urdf", "rollout"], "urdf"),
        (vec!["rollout", "--controller", "magic"], "magic"),
    ];
    for (args, needle) in cases {
        let out = t.naohrl(&args);
        assert_eq!(out.status, 2, "{args:?}: {}", out.stderr);
        assert!(out.stderr.contains(needle), "{args:?}: {}", out.stderr);
        assert!(!out.stderr.contains("panicked"), "{args:?}: {}", out.stderr);
    }
}

#[test]
fn a_urdf_without_the_robots_links_and_joints_is_refused_by_name() {
    let broken =
        RobotModel::from_urdf_str("<robot name=\"x\"><link name=\"torso\">", "broken.urdf");
    let e = broken.unwrap_err().to_string();
    assert!(e.contains("broken.urdf"), "{e}");
    let bare = RobotModel::from_urdf_str(
        "<robot name=\"x\"><link name=\"torso\"/></robot>",
        "bare.urdf",
    );
    let e = bare.unwrap_err().to_string();
    assert!(e.contains("bare.urdf") && e.contains("LFoot"), "{e}");
}
