//! k-means selection of representative points, shared by the one-step fit and the
//! gait-step planner so both pick their design states the same way.

use rand::RngExt;

use crate::seeding::Rng;

/// k-means (k-means++ seeding, 25 Lloyd iterations) on `pts` (already normalised); the
/// indices of the points nearest each centre, distinct, in centre order.
pub(crate) fn kmeans_nearest(pts: &[Vec<f64>], k: usize, rng: &mut Rng) -> Vec<usize> {
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
    let k = k.min(pts.len());
    let mut centres: Vec<Vec<f64>> = vec![pts[rng.random_range(0..pts.len())].clone()];
    let mut d2: Vec<f64> = pts.iter().map(|p| dist2(p, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = d2.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut u = rng.random_range(0.0..total);
        let mut pick = pts.len() - 1;
        for (i, &w) in d2.iter().enumerate() {
            if u < w {
                pick = i;
                break;
            }
            u -= w;
        }
        centres.push(pts[pick].clone());
        let last = centres.len() - 1;
        for (i, p) in pts.iter().enumerate() {
            d2[i] = d2[i].min(dist2(p, &centres[last]));
        }
    }
    let nearest = |p: &[f64], centres: &[Vec<f64>]| -> usize {
        (0..centres.len())
            .min_by(|&a, &b| dist2(p, &centres[a]).total_cmp(&dist2(p, &centres[b])))
            .expect("at least one centre")
    };
    let dim = pts[0].len();
    for _ in 0..25 {
        let mut sums = vec![vec![0.0; dim]; centres.len()];
        let mut counts = vec![0usize; centres.len()];
        for p in pts {
            let c = nearest(p, &centres);
            counts[c] += 1;
            for j in 0..dim {
                sums[c][j] += p[j];
            }
        }
        for c in 0..centres.len() {
            if counts[c] > 0 {
                centres[c] = sums[c].iter().map(|s| s / counts[c] as f64).collect();
            }
        }
    }
    let mut chosen: Vec<usize> = Vec::new();
    for c in &centres {
        let i = (0..pts.len())
            .min_by(|&a, &b| dist2(&pts[a], c).total_cmp(&dist2(&pts[b], c)))
            .expect("at least one point");
        if !chosen.contains(&i) {
            chosen.push(i);
        }
    }
    chosen
}
