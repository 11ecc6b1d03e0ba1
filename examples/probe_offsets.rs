//! Probe: the CoP error of constant ankle offsets, per stage.
use naohrl::config::Config;
use naohrl::control::{run_episode, ControlError, Controller};
use naohrl::task::{Stage, StepInfo};
use rayon::prelude::*;

struct Constant(Vec<f64>);
impl Controller for Constant {
    fn name(&self) -> String {
        "constant".into()
    }
    fn act(&mut self, _o: &[f64], _i: &StepInfo) -> Result<Vec<f64>, ControlError> {
        Ok(self.0.clone())
    }
    fn frozen(&self) -> Box<dyn Controller> {
        Box::new(Constant(self.0.clone()))
    }
}

fn main() {
    let cfg = Config::embedded_default();
    let args: Vec<String> = std::env::args().collect();
    let stage = match args.get(1).map(String::as_str) {
        Some("downhill") => Stage::Downhill,
        Some("rotating") => Stage::Rotating,
        _ => Stage::Uphill,
    };
    let platform = cfg.stages.platform(stage);
    let seeds = naohrl::train::trial::eval_seeds(cfg.seed, stage, 0, 8);
    let mut cases = vec![];
    for p in [-0.1, -0.075, -0.05, -0.025, 0.0, 0.025, 0.05] {
        for r in [-0.03, 0.0, 0.03] {
            cases.push((p, r));
        }
    }
    let res: Vec<_> = cases
        .par_iter()
        .map(|&(p, r)| {
            let mut env = cfg.env_spec().make(platform).unwrap();
            let mut a = vec![0.0; 10];
            a[3] = p;
            a[8] = p;
            a[4] = r;
            a[9] = r;
            let mut c = Constant(a);
            let mut errs = vec![];
            let mut falls = 0;
            for &s in &seeds {
                let st = run_episode(&mut env, &mut c, s, 500, &mut ()).unwrap();
                if st.fell {
                    falls += 1;
                }
                if let Some(e) = st.mean_ss_cop_error_m {
                    errs.push(e);
                }
            }
            let m = errs.iter().sum::<f64>() / errs.len() as f64;
            (p, r, m, falls)
        })
        .collect();
    for (p, r, m, f) in res {
        println!("{stage:?} pitch {p:+.3} roll {r:+.3}: {m:.4} falls {f}");
    }
}
