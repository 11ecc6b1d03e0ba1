//! naohrl bench gp: GP performance figures on synthetic 22-d data (the layer-1 input
//! width), one output: exact fit with hyperparameter optimisation (L-BFGS, at most
//! `[hgp] max_iters` iterations) at N = 1000, 2000, 4000; prediction of 10,000 points with
//! variance and its held-out error; the sparse approximation (`[hgp] inducing_points`) at N = 4000, its fit time
//! and its accuracy against the exact GP with the same hyperparameters.
//! One JSON line per figure with `--json`; the summary last.

use std::time::Instant;

use faer::Mat;
use rand_distr::{Distribution, StandardNormal};
use serde_json::json;

use crate::gp::sparse::{random_subset, select_rows};
use crate::gp::{fit_hyperparameters, ExactGp, FitOptions, SparseGp};
use crate::seeding::{rng_for, stream};

const DIM: usize = 22;
const TEST_POINTS: usize = 10_000;

/// Synthetic data: a smooth function of 6 of the 22 inputs plus noise, inputs ~ N(0, 1).
fn data(n: usize, seed: u64, index: u64) -> (Mat<f64>, Vec<f64>) {
    let mut rng = rng_for(seed, &[stream::BENCH, 0x47, index]);
    let x: Mat<f64> = Mat::from_fn(n, DIM, |_, _| StandardNormal.sample(&mut rng));
    let y = (0..n)
        .map(|i| {
            let e: f64 = StandardNormal.sample(&mut rng);
            (x[(i, 0)]).sin() + 0.5 * x[(i, 1)] * x[(i, 2)] - 0.3 * x[(i, 3)]
                + 0.2 * (x[(i, 4)] + x[(i, 5)]).cos()
                + 0.1 * e
        })
        .collect();
    (x, y)
}

/// The task's training set of `n` points (each N its own draw).
fn training_set(n: usize, seed: u64) -> (Mat<f64>, Vec<f64>) {
    data(n, seed, n as u64)
}

/// The held-out set every model predicts.
fn test_set(seed: u64) -> (Mat<f64>, Vec<f64>) {
    data(TEST_POINTS, seed, 99)
}

fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f64>() / a.len().max(1) as f64).sqrt()
}

/// Population standard deviation of `v`.
fn std_dev(v: &[f64]) -> f64 {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// The held-out points every model predicts, and their target's standard deviation.
struct TestSet {
    x: Mat<f64>,
    y: Vec<f64>,
    std: f64,
}

/// An exact GP fitted with hyperparameter optimisation, on its training data.
struct ExactFit {
    gp: ExactGp,
    x: Mat<f64>,
    y: Vec<f64>,
}

pub fn execute(ctx: &super::Ctx) -> anyhow::Result<()> {
    let seed = ctx.config.seed;
    let options = FitOptions {
        max_iters: ctx.config.hgp.max_iters,
        ..Default::default()
    };
    let pool = ctx.pool()?;
    let (x, y) = test_set(seed);
    let std = std_dev(&y);
    let test = TestSet { x, y, std };
    let mut fits = Vec::new();
    let mut exact_4000 = None;
    for n in [1000usize, 2000, 4000] {
        let (line, fit) = bench_exact(ctx, &pool, &options, &test, n)?;
        fits.push(line);
        if n == 4000 {
            exact_4000 = Some(fit);
        }
    }
    let exact = exact_4000.expect("the N = 4000 fit ran");
    let sparse_line = bench_sparse(ctx, &pool, &options, &test, &exact)?;
    let summary = json!({ "summary": "bench gp", "exact": fits, "sparse": sparse_line });
    ctx.emit(&summary, || {
        let times: Vec<String> = fits
            .iter()
            .map(|f| format!("N={} {:.2} s", f["n"], f["fit_s"].as_f64().unwrap_or(0.0)))
            .collect();
        format!("bench gp: exact fit {}", times.join(", "))
    });
    Ok(())
}

/// The exact GP at N = `n`: fit, prediction of the test set and its held-out error;
/// emits its line.
fn bench_exact(
    ctx: &super::Ctx,
    pool: &rayon::ThreadPool,
    options: &FitOptions,
    test: &TestSet,
    n: usize,
) -> anyhow::Result<(serde_json::Value, ExactFit)> {
    let seed = ctx.config.seed;
    let (x, y) = training_set(n, seed);
    let start = Instant::now();
    let (gp, report) = fit_hyperparameters(x.as_ref(), &y, None, options)?;
    let fit_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let pred = pool.install(|| gp.predict(test.x.as_ref()));
    let predict_s = start.elapsed().as_secs_f64();
    anyhow::ensure!(
        pred.var.iter().all(|v| v.is_finite()),
        "non-finite variance"
    );
    // Held-out error on the 10,000 test points (noisy targets, noise sd 0.1).
    let rmse_rel = rms_diff(&pred.mean, &test.y) / test.std;
    let line = json!({
        "bench": "gp_exact_fit", "n": n, "dim": DIM, "fit_s": fit_s,
        "iterations": report.iterations, "evaluations": report.evaluations,
        "warm_start_points": report.warm_start_points,
        "warm_start_evaluations": report.warm_start_evaluations,
        "termination": report.termination, "lml": report.lml,
        "test_rmse_rel": rmse_rel, "predict_10k_s": predict_s,
        "threads": ctx.threads,
    });
    ctx.emit(&line, || {
        let warm = if report.warm_start_points > 0 {
            format!(
                " after {} on subsets of ≤{} rows",
                report.warm_start_evaluations, report.warm_start_points
            )
        } else {
            String::new()
        };
        format!(
            "exact GP N={n:>4} d={DIM}: fit {fit_s:.2} s ({} iterations, {} evaluations on all \
             N{warm}; {}), LML {:.2}, held-out RMSE {rmse_rel:.4}·std(y); predict \
             {TEST_POINTS} points with variance {predict_s:.2} s",
            report.iterations, report.evaluations, report.termination, report.lml
        )
    });
    Ok((line, ExactFit { gp, x, y }))
}

/// Sparse: hyperparameters on the inducing subset, VFE posterior on all of `exact`'s
/// points; its accuracy against the exact GP with the sparse model's hyperparameters and
/// against `exact` (its own fitted ones), both relative to the target std. Emits its line.
fn bench_sparse(
    ctx: &super::Ctx,
    pool: &rayon::ThreadPool,
    options: &FitOptions,
    test: &TestSet,
    exact: &ExactFit,
) -> anyhow::Result<serde_json::Value> {
    let (x, y) = (&exact.x, &exact.y);
    let m = ctx.config.hgp.inducing_points;
    let start = Instant::now();
    let mut rng = rng_for(ctx.config.seed, &[stream::BENCH, 0x47, 1]);
    let subset = random_subset(x.nrows(), m, &mut rng);
    let x_sub = select_rows(x.as_ref(), &subset);
    let y_sub: Vec<f64> = subset.iter().map(|&i| y[i]).collect();
    let (sub_gp, _) = fit_hyperparameters(x_sub.as_ref(), &y_sub, None, options)?;
    let sparse =
        pool.install(|| SparseGp::fit(x.as_ref(), y, None, sub_gp.hyper.clone(), x_sub.as_ref()))?;
    let sparse_fit_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let ps = pool.install(|| sparse.predict(test.x.as_ref()));
    let sparse_predict_s = start.elapsed().as_secs_f64();
    let same = ExactGp::fit(x.as_ref(), y, None, sub_gp.hyper.clone())?;
    let pe_same = pool.install(|| same.predict(test.x.as_ref()));
    let pe_own = pool.install(|| exact.gp.predict(test.x.as_ref()));
    let std_y = std_dev(y);
    let sd = |v: &[f64], noise: f64| v.iter().map(|s| (s + noise).sqrt()).collect::<Vec<_>>();
    let noise = sub_gp.hyper.noise_var();
    let mean_rel_same = rms_diff(&ps.mean, &pe_same.mean) / std_y;
    let sd_rel_same = rms_diff(&sd(&ps.var, noise), &sd(&pe_same.var, noise)) / std_y;
    let mean_rel_own = rms_diff(&ps.mean, &pe_own.mean) / std_y;
    let sparse_line = json!({
        "bench": "gp_sparse", "n": x.nrows(), "inducing": m, "fit_s": sparse_fit_s,
        "predict_10k_s": sparse_predict_s,
        "mean_rms_diff_rel_same_hyper": mean_rel_same,
        "sd_rms_diff_rel_same_hyper": sd_rel_same,
        "mean_rms_diff_rel_exact_fit": mean_rel_own,
    });
    ctx.emit(&sparse_line, || {
        format!(
            "sparse GP N={} M={m}: fit {sparse_fit_s:.2} s, predict {TEST_POINTS} {sparse_predict_s:.2} s; \
             vs exact (same hyperparameters): mean RMS diff {:.2e}·std(y), sd RMS diff {:.2e}·std(y); \
             vs exact (own fit): mean RMS diff {:.2e}·std(y)",
            x.nrows(), mean_rel_same, sd_rel_same, mean_rel_own
        )
    });
    Ok(sparse_line)
}
