//! Probe: one controller on one platform for a list of episode seeds; prints one line per
//! episode (how it ended, distance, time, how long the ankle-pitch offset sat at its
//! bound) and, with `--trace FILE`, the first episode's steps as CSV.
//!
//! cargo run --release --example probe_round -- [--config C] [--set k=v]... \
//!     --controller feedback:uphill --platform pitch:12 --seeds 1,2,3 [--trace t.csv]

use std::io::Write;

use naohrl::config::Config;
use naohrl::control::{run_episode, ControlError, LoadedController, StepObserver};
use naohrl::sim::PlatformSpec;
use naohrl::task::{BalanceEnv, StepInfo};

struct Trace {
    rows: Vec<String>,
    max_pitch_offset: f64,
    saturated_steps: usize,
    steps: usize,
    bound: f64,
    max_yaw: f64,
    last_y: f64,
    offset_sum: [f64; 10],
}

impl StepObserver<BalanceEnv> for Trace {
    fn on_step(&mut self, env: &BalanceEnv, info: &StepInfo) -> Result<(), ControlError> {
        let o = info.offset_rad;
        let torso = env.world().torso_pose();
        let q = torso.quaternion;
        // Torso pitch from vertical: the body z axis' tilt in the x-z plane.
        let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
        let zx = 2.0 * (x * z + w * y);
        let zz = 1.0 - 2.0 * (x * x + y * y);
        let torso_pitch = zx.atan2(zz);
        let pitch = o[3].abs().max(o[8].abs());
        self.max_yaw = self.max_yaw.max(yaw(q).abs());
        self.last_y = torso.translation[1];
        self.max_pitch_offset = self.max_pitch_offset.max(pitch);
        self.steps += 1;
        for (sum, v) in self.offset_sum.iter_mut().zip(o) {
            *sum += v;
        }
        if pitch >= self.bound - 1e-9 {
            self.saturated_steps += 1;
        }
        self.rows.push(format!(
            "{:.3},{:?},{:?},{},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{},{:.4},{:.4},{:.4}",
            info.time_s,
            info.phase,
            info.support_foot,
            info.physical_single_support as u8,
            info.measured_cop_m[0] - info.desired_cop_m[0],
            info.measured_cop_m[1] - info.desired_cop_m[1],
            o[3],
            o[8],
            o[4],
            o[1],
            o[2],
            torso_pitch,
            info.distance_m,
            info.swing_load_fraction,
            info.fell as u8,
            torso.translation[0],
            torso.translation[1],
            yaw(q)
        ));
        Ok(())
    }
}

/// Experimental: the wrapped controller's ankle offsets on the swing foot zeroed
/// (`PROBE_SWING=zero`) or only in single support (`single`).
struct SwingMask {
    inner: Box<dyn naohrl::control::Controller>,
    mode: String,
}

impl naohrl::control::Controller for SwingMask {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn begin_episode(&mut self) {
        self.inner.begin_episode()
    }
    fn act(&mut self, o: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let mut a = self.inner.act(o, info)?;
        let swing = match info.support_foot {
            naohrl::task::Foot::Left => [8, 9],
            naohrl::task::Foot::Right => [3, 4],
        };
        let single = info.phase == naohrl::task::SupportPhase::Single;
        if self.mode == "zero" || single {
            for k in swing {
                a[k] = 0.0;
            }
        }
        Ok(a)
    }
    fn frozen(&self) -> Box<dyn naohrl::control::Controller> {
        self.inner.frozen()
    }
}

/// Experimental: white noise of σ (`PROBE_NOISE`) and a constant bias (`PROBE_BIAS=k:v,k:v`)
/// added to the wrapped controller's action.
struct Perturb {
    inner: Box<dyn naohrl::control::Controller>,
    sigma: f64,
    bias: Vec<(usize, f64)>,
    rng: naohrl::seeding::Rng,
}

impl naohrl::control::Controller for Perturb {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn begin_episode(&mut self) {
        self.inner.begin_episode()
    }
    fn act(&mut self, o: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let mut a = self.inner.act(o, info)?;
        for v in a.iter_mut() {
            let n: f64 =
                rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut self.rng);
            *v += self.sigma * n;
        }
        for &(k, b) in &self.bias {
            a[k] += b;
        }
        Ok(a)
    }
    fn frozen(&self) -> Box<dyn naohrl::control::Controller> {
        self.inner.frozen()
    }
}

/// Experimental: −k × the sensed pitch added to both ankle pitches (`PROBE_FF=k`).
struct FeedForward {
    inner: Box<dyn naohrl::control::Controller>,
    k: f64,
    limit: f64,
}

impl naohrl::control::Controller for FeedForward {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn begin_episode(&mut self) {
        self.inner.begin_episode()
    }
    fn act(&mut self, o: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let mut a = self.inner.act(o, info)?;
        for k in [3, 8] {
            a[k] = (a[k] - self.k * info.sensed_tilt_rad[0]).clamp(-self.limit, self.limit);
        }
        Ok(a)
    }
    fn frozen(&self) -> Box<dyn naohrl::control::Controller> {
        self.inner.frozen()
    }
}

fn yaw(q: [f64; 4]) -> f64 {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mut config, mut sets, mut controller, mut platform, mut seeds, mut trace) = (
        None,
        Vec::new(),
        "nominal".to_string(),
        "flat".to_string(),
        vec![1u64],
        None,
    );
    let mut i = 0;
    while i < args.len() {
        let v = args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--config" => config = Some(std::path::PathBuf::from(v)),
            "--set" => sets.push(v),
            "--controller" => controller = v,
            "--platform" => platform = v,
            "--seeds" => seeds = v.split(',').map(|s| s.parse().unwrap()).collect(),
            "--trace" => trace = Some(v),
            other => anyhow::bail!("unknown argument {other}"),
        }
        i += 2;
    }
    let cfg = Config::load(config.as_deref(), &sets)?;
    let spec: PlatformSpec = platform.parse()?;
    let loaded = LoadedController::load(&controller.parse()?, 1, &cfg.feedback, &cfg.task)?;
    let mut env = cfg.env_spec().make(spec)?;
    let bound = cfg.feedback.max_offset_rad;
    let ff: Option<f64> = std::env::var("PROBE_FF").ok().map(|v| v.parse().unwrap());
    for (n, &seed) in seeds.iter().enumerate() {
        let mut c: Box<dyn naohrl::control::Controller> =
            match std::env::var("PROBE_SWING").ok().as_deref() {
                Some(mode) => Box::new(SwingMask {
                    inner: loaded.instantiate(),
                    mode: mode.to_string(),
                }),
                None => loaded.instantiate(),
            };
        if let Some(k) = ff {
            c = Box::new(FeedForward {
                inner: c,
                k,
                limit: cfg.task.offset_limit_rad,
            });
        }
        let sigma: f64 = std::env::var("PROBE_NOISE")
            .ok()
            .map_or(0.0, |v| v.parse().unwrap());
        let bias: Vec<(usize, f64)> = std::env::var("PROBE_BIAS")
            .ok()
            .map(|v| {
                v.split(',')
                    .map(|kv| {
                        let (k, b) = kv.split_once(':').unwrap();
                        (k.parse::<usize>().unwrap(), b.parse::<f64>().unwrap())
                    })
                    .collect()
            })
            .unwrap_or_default();
        if sigma > 0.0 || !bias.is_empty() {
            c = Box::new(Perturb {
                inner: c,
                sigma,
                bias,
                rng: naohrl::seeding::rng_for(seed, &[99]),
            });
        }
        let mut t = Trace {
            rows: Vec::new(),
            max_pitch_offset: 0.0,
            saturated_steps: 0,
            steps: 0,
            bound,
            max_yaw: 0.0,
            last_y: 0.0,
            offset_sum: [0.0; 10],
        };
        let stats = run_episode(&mut env, c.as_mut(), seed, 2500, &mut t)?;
        println!(
            "seed {seed} end {:?} fall {:?} distance {:.3} time {:.1} max|pitch offset| {:.3} saturated {:.2} ss-error {:.4} max|yaw| {:.3} y {:.3}",
            env.end(),
            env.fall_reason(),
            stats.distance_m,
            stats.time_s,
            t.max_pitch_offset,
            t.saturated_steps as f64 / t.steps.max(1) as f64,
            stats.mean_ss_cop_error_m.unwrap_or(f64::NAN),
            t.max_yaw,
            t.last_y
        );
        if std::env::var("PROBE_MEAN_OFFSETS").is_ok() {
            let mean: Vec<String> = t
                .offset_sum
                .iter()
                .map(|s| format!("{:+.3}", s / t.steps.max(1) as f64))
                .collect();
            println!("  mean offsets {}", mean.join(" "));
        }
        if n == 0 {
            if let Some(path) = &trace {
                let mut f = std::fs::File::create(path)?;
                writeln!(f, "t,phase,support,counted,ex,ey,lap,rap,lar,lhp,lkp,torso_pitch,distance,swing_load,fell,torso_x,torso_y,yaw")?;
                for r in &t.rows {
                    writeln!(f, "{r}")?;
                }
            }
        }
    }
    Ok(())
}
