use naohrl::hgp::gait_step_artifact::load;
use naohrl::hgp::gait_step_controller::GaitStepController;
use std::time::Instant;
fn main() {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap());
    let loaded = load(&dir).unwrap();
    let m = loaded.model.clone();
    let t = Instant::now();
    let n = 200;
    for i in 0..n {
        let e = [-0.02 + 0.0001 * i as f64, 0.001];
        std::hint::black_box(m.decide(e, naohrl::task::Foot::Left, &[-0.02, 0.0], naohrl::hgp::gait_step::Search::CoordinateDescent{sweeps: 2}));
    }
    println!("decide n2={} : {:.3} ms", m.layer2_x.nrows(), t.elapsed().as_secs_f64() * 1e3 / n as f64);
    let mut c = GaitStepController::new(loaded);
    let t = Instant::now();
    for _ in 0..20 { c.refit().unwrap(); }
    println!("refit: {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / 20.0);
    let t = Instant::now();
    c.refit_hyperparameters().unwrap();
    println!("hyper refit: {:.3} ms", t.elapsed().as_secs_f64() * 1e3);
}
