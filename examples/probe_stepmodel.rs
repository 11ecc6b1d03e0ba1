//! Probe: a gait-step model (held ankle offsets per gait step → the step's mean CoP error).
use faer::Mat;
use naohrl::config::Config;
use naohrl::control::{run_episode, ControlError, Controller};
use naohrl::gp::{GpModel, ModelSettings};
use naohrl::hgp::cost::SaturatingCost;
use naohrl::seeding::{derive_seed, rng_for, Rng};
use naohrl::task::{Foot, Stage, StepInfo};
use rand::RngExt;

#[derive(Clone, Copy, Debug)]
struct Rec {
    x: [f64; 7],
    e: [f64; 2],
}

#[derive(Clone)]
enum Mode {
    Random(f64),
    Model,
    Zero,
}

#[derive(Clone)]
struct StepCtl {
    mode: Mode,
    gp: Option<GpModel>,
    rng: Rng,
    half: bool,
    o: [f64; 2],
    o_prev: [f64; 2],
    e_prev: [f64; 2],
    foot: f64,
    sum: [f64; 2],
    count: usize,
    z: [f64; 5],
    records: Vec<Rec>,
    sigma: f64,
    grid: Vec<[f64; 2]>,
}

impl StepCtl {
    fn new(mode: Mode, gp: Option<GpModel>, seed: u64) -> Self {
        let levels: Vec<f64> = (0..11).map(|i| -0.1 + 0.02 * i as f64).collect();
        let mut grid = vec![];
        for &p in &levels {
            for &r in &levels {
                grid.push([p, r]);
            }
        }
        StepCtl {
            mode,
            gp,
            rng: rng_for(seed, &[77]),
            half: false,
            o: [0.0; 2],
            o_prev: [0.0; 2],
            e_prev: [0.0; 2],
            foot: 1.0,
            sum: [0.0; 2],
            count: 0,
            z: [0.0; 5],
            records: vec![],
            sigma: 0.01,
            grid,
        }
    }
    fn decide(&mut self) -> [f64; 2] {
        match self.mode {
            Mode::Zero => [0.0, 0.0],
            Mode::Random(r) => {
                let lv = |rng: &mut Rng| -r + 2.0 * r * (rng.random_range(0..11) as f64) / 10.0;
                [lv(&mut self.rng), lv(&mut self.rng)]
            }
            Mode::Model => {
                let gp = self.gp.as_ref().unwrap();
                let xs = Mat::from_fn(self.grid.len(), 7, |i, j| {
                    if j < 5 {
                        self.z[j]
                    } else {
                        self.grid[i][j - 5]
                    }
                });
                let p = gp.predict_all(xs.as_ref());
                let cost = SaturatingCost {
                    target_m: [0.0, 0.0],
                    sigma_m: self.sigma,
                };
                let nv = [gp.noise_var(0), gp.noise_var(1)];
                let mut best = (f64::INFINITY, [0.0; 2]);
                for i in 0..self.grid.len() {
                    let c = cost.expected_diag(
                        [p[0].mean[i], p[1].mean[i]],
                        [p[0].var[i] + nv[0], p[1].var[i] + nv[1]],
                    );
                    if c < best.0 {
                        best = (c, self.grid[i]);
                    }
                }
                best.1
            }
        }
    }
}

impl Controller for StepCtl {
    fn name(&self) -> String {
        "step".into()
    }
    fn begin_episode(&mut self) {
        self.half = false;
        self.o = [0.0; 2];
        self.o_prev = [0.0; 2];
        self.e_prev = [0.0; 2];
        self.sum = [0.0; 2];
        self.count = 0;
        self.foot = 1.0;
        self.z = [0.0, 0.0, 0.0, 0.0, 1.0];
    }
    fn act(&mut self, _obs: &[f64], info: &StepInfo) -> Result<Vec<f64>, ControlError> {
        let half = info.gait_cycle_phase >= 0.5;
        if half != self.half {
            self.half = half;
            // close the window
            if self.count >= 5 {
                let e = [
                    self.sum[0] / self.count as f64,
                    self.sum[1] / self.count as f64,
                ];
                let mut x = [0.0; 7];
                x[..5].copy_from_slice(&self.z);
                x[5] = self.o[0];
                x[6] = self.o[1];
                self.records.push(Rec { x, e });
                self.e_prev = e;
            } else {
                self.e_prev = [0.0; 2];
            }
            self.o_prev = self.o;
            self.foot = if info.support_foot == Foot::Left {
                1.0
            } else {
                -1.0
            };
            self.z = [
                self.e_prev[0],
                self.e_prev[1],
                self.o_prev[0],
                self.o_prev[1],
                self.foot,
            ];
            self.sum = [0.0; 2];
            self.count = 0;
            self.o = self.decide();
        }
        if info.physical_single_support && !info.fell {
            self.sum[0] += info.measured_cop_m[0] - info.desired_cop_m[0];
            self.sum[1] += info.measured_cop_m[1] - info.desired_cop_m[1];
            self.count += 1;
        }
        let mut a = vec![0.0; 10];
        a[3] = self.o[0];
        a[8] = self.o[0];
        a[4] = self.o[1];
        a[9] = self.o[1];
        Ok(a)
    }
    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

fn fit(recs: &[Rec], rng: &mut Rng) -> GpModel {
    let x = Mat::from_fn(recs.len(), 7, |i, j| recs[i].x[j]);
    let y = Mat::from_fn(recs.len(), 2, |i, j| recs[i].e[j]);
    let (gp, rep) =
        GpModel::fit(x.as_ref(), y.as_ref(), None, &ModelSettings::default(), rng).unwrap();
    eprintln!(
        "fit n={} lml {:?}",
        recs.len(),
        rep.iter().map(|r| r.lml).collect::<Vec<_>>()
    );
    eprintln!(
        "  ls x {:?}",
        gp.raw_lengthscales(0)
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect::<Vec<_>>()
    );
    eprintln!(
        "  ls y {:?}",
        gp.raw_lengthscales(1)
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect::<Vec<_>>()
    );
    gp
}

fn main() {
    let cfg = Config::embedded_default();
    let args: Vec<String> = std::env::args().collect();
    let stage = match args.get(1).map(String::as_str) {
        Some("downhill") => Stage::Downhill,
        Some("rotating") => Stage::Rotating,
        _ => Stage::Uphill,
    };
    let range: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(0.03);
    let n_collect: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(200);
    let platform = cfg.stages.platform(stage);
    let mut env = cfg.env_spec().make(platform).unwrap();
    // collect
    let mut col = StepCtl::new(Mode::Random(range), None, 5);
    let mut falls = 0;
    for ep in 0..n_collect {
        let st = run_episode(
            &mut env,
            &mut col,
            derive_seed(9, &[ep as u64]),
            250,
            &mut (),
        )
        .unwrap();
        if st.fell {
            falls += 1;
        }
    }
    eprintln!("collected {} windows, {} falls", col.records.len(), falls);
    let mut rng = rng_for(3, &[1]);
    let base = col.records.clone();
    let gp = fit(&base, &mut rng);
    let seeds = naohrl::train::trial::eval_seeds(cfg.seed, stage, 0, 4);
    let eval = |ctl: &StepCtl, env: &mut naohrl::task::BalanceEnv| -> (f64, usize, [f64; 2]) {
        let mut c = ctl.clone();
        let mut errs = vec![];
        let mut f = 0;
        for &s in &seeds {
            let st = run_episode(env, &mut c, s, 500, &mut ()).unwrap();
            if st.fell {
                f += 1;
            }
            if let Some(e) = st.mean_ss_cop_error_m {
                errs.push(e);
            }
        }
        let mean_o = c
            .records
            .iter()
            .fold([0.0, 0.0], |a, r| [a[0] + r.x[5], a[1] + r.x[6]]);
        let n = c.records.len().max(1) as f64;
        (
            errs.iter().sum::<f64>() / errs.len() as f64,
            f,
            [mean_o[0] / n, mean_o[1] / n],
        )
    };
    let zero = StepCtl::new(Mode::Zero, None, 1);
    println!("nominal {:?}", eval(&zero, &mut env));
    let mut ctl = StepCtl::new(Mode::Model, Some(gp), 1);
    println!("ep 0 {:?}", eval(&ctl, &mut env));
    for ep in 1..=40 {
        ctl.records.clear();
        run_episode(
            &mut env,
            &mut ctl,
            derive_seed(11, &[ep as u64]),
            500,
            &mut (),
        )
        .unwrap();
        let new = ctl.records.clone();
        let mut all = base.clone();
        all.extend(ONLINE.with(|o| {
            o.borrow_mut().extend(new);
            o.borrow().clone()
        }));
        let g = ctl.gp.as_ref().unwrap();
        let x = Mat::from_fn(all.len(), 7, |i, j| all[i].x[j]);
        let y = Mat::from_fn(all.len(), 2, |i, j| all[i].e[j]);
        ctl.gp = Some(if ep % 5 == 0 {
            fit(&all, &mut rng)
        } else {
            g.refit_exact(x.as_ref(), y.as_ref(), None).unwrap()
        });
        ctl.records.clear();
        if ep % 5 == 0 {
            println!("ep {ep} {:?}", eval(&ctl, &mut env));
        }
    }
}

thread_local! { static ONLINE: std::cell::RefCell<Vec<Rec>> = const { std::cell::RefCell::new(Vec::new()) }; }
