//! The model-based controller's on-line data: every transition it has seen in its trial,
//! kept as a capped, diversity-preserving subset.
//!
//! Keeping only the newest points (a sliding window) forgets every state the robot has
//! not visited in the last few seconds, so the model cannot improve across episodes. Here
//! the pool keeps up to `cap` points; when a new one makes it overfull, the closest pair of
//! points (in the layer-2 input space scaled by the fitted model's input standard
//! deviations) loses its older member. Dense regions thin out, rarely visited states
//! stay, and a changed environment replaces the old transitions it revisits (the older
//! of two near-duplicates goes), while memory stays at `cap` points.
//!
//! Each point keeps its nearest neighbour (the smallest distance, the smallest index on a
//! tie), updated incrementally: O(cap · width) per insertion, a full recomputation only for
//! the points whose neighbour was removed. Points stay in insertion order, so the pool is a
//! function of the sequence of insertions alone, and a pool rebuilt from its points
//! ([`OnlinePool::from_points`]) is the same pool.

use faer::Mat;
use serde::{Deserialize, Serialize};

/// One on-line transition for D2: input [s, a] (raw units) and its CoP change (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlinePoint {
    pub x: Vec<f64>,
    pub dcop: [f64; 2],
}

/// The capped pool (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct OnlinePool {
    cap: usize,
    /// 1 / scale of each input column.
    inv_scale: Vec<f64>,
    points: Vec<OnlinePoint>,
    /// Per point: squared scaled distance to its nearest neighbour and that neighbour's
    /// index (`usize::MAX` while alone).
    nearest: Vec<(f64, usize)>,
    /// Points ever inserted (including those dropped since).
    seen: u64,
}

impl OnlinePool {
    /// An empty pool of at most `cap` points; distances divide column j by `scale[j]`.
    pub fn new(cap: usize, scale: &[f64]) -> OnlinePool {
        OnlinePool {
            cap,
            inv_scale: scale
                .iter()
                .map(|s| {
                    if *s > 0.0 && s.is_finite() {
                        1.0 / s
                    } else {
                        1.0
                    }
                })
                .collect(),
            points: Vec::new(),
            nearest: Vec::new(),
            seen: 0,
        }
    }

    /// The pool that inserting `points` in order (without any drop) would give, with `seen`
    /// insertions counted: what a checkpoint restores.
    pub fn from_points(cap: usize, scale: &[f64], points: Vec<OnlinePoint>, seen: u64) -> Self {
        let mut pool = OnlinePool::new(cap, scale);
        pool.points = points;
        pool.nearest = (0..pool.points.len()).map(|i| pool.nearest_of(i)).collect();
        pool.seen = seen;
        pool
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn cap(&self) -> usize {
        self.cap
    }

    /// Transitions ever inserted.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    pub fn points(&self) -> &[OnlinePoint] {
        &self.points
    }

    /// Layer 2's data D2 ∪ pool: `base` (the fitted design x, CoP change, noise), then the
    /// pool's points. A measured point scatters by the observation noise (layer 1's noise
    /// variance); layer 2's own noise term is fitted to smooth targets.
    pub fn design_data(
        &self,
        base: [&Mat<f64>; 3],
        obs_noise_var: [f64; 2],
    ) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let [base_x, base_y, base_noise] = base;
        let nb = base_x.nrows();
        let n = nb + self.points.len();
        let online = &self.points;
        let x = Mat::from_fn(n, base_x.ncols(), |i, j| {
            if i < nb {
                base_x[(i, j)]
            } else {
                online[i - nb].x[j]
            }
        });
        let y = Mat::from_fn(n, 2, |i, c| {
            if i < nb {
                base_y[(i, c)]
            } else {
                online[i - nb].dcop[c]
            }
        });
        let noise = Mat::from_fn(n, 2, |i, c| {
            if i < nb {
                base_noise[(i, c)]
            } else {
                obs_noise_var[c]
            }
        });
        (x, y, noise)
    }

    fn dist2(&self, a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .zip(&self.inv_scale)
            .map(|((x, y), s)| ((x - y) * s).powi(2))
            .sum()
    }

    /// The nearest other point of point `i` (smallest index on a tie).
    fn nearest_of(&self, i: usize) -> (f64, usize) {
        let mut best = (f64::INFINITY, usize::MAX);
        for (j, p) in self.points.iter().enumerate() {
            if j != i {
                let d = self.dist2(&self.points[i].x, &p.x);
                if d < best.0 {
                    best = (d, j);
                }
            }
        }
        best
    }

    /// Adds a point; drops one if the pool is then over its cap (module doc).
    pub fn insert(&mut self, point: OnlinePoint) {
        self.seen += 1;
        if self.cap == 0 {
            return;
        }
        let new = self.points.len();
        let mut own = (f64::INFINITY, usize::MAX);
        for (j, p) in self.points.iter().enumerate() {
            let d = self.dist2(&point.x, &p.x);
            if d < own.0 {
                own = (d, j);
            }
            // Strictly nearer: on a tie the existing (smaller) index stays.
            if d < self.nearest[j].0 {
                self.nearest[j] = (d, new);
            }
        }
        self.points.push(point);
        self.nearest.push(own);
        if self.points.len() > self.cap {
            let closest = (0..self.nearest.len())
                .min_by(|&a, &b| {
                    self.nearest[a]
                        .0
                        .total_cmp(&self.nearest[b].0)
                        .then(a.cmp(&b))
                })
                .expect("more than cap >= 1 points");
            // The older (smaller index) of the closest pair goes.
            self.remove(closest.min(self.nearest[closest].1));
        }
    }

    fn remove(&mut self, r: usize) {
        self.points.remove(r);
        self.nearest.remove(r);
        for i in 0..self.nearest.len() {
            let (_, j) = self.nearest[i];
            if j == r {
                self.nearest[i] = self.nearest_of(i);
            } else if j > r && j != usize::MAX {
                self.nearest[i].1 = j - 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::rng_for;
    use rand::RngExt;

    #[test]
    fn the_pool_stays_capped_keeps_outliers_and_rebuilds_identically() {
        let mut rng = rng_for(5, &[1]);
        let mut pool = OnlinePool::new(20, &[1.0, 1.0]);
        // A far outlier first, then many points in a small cluster.
        pool.insert(OnlinePoint {
            x: vec![100.0, 100.0],
            dcop: [0.0; 2],
        });
        for _ in 0..300 {
            pool.insert(OnlinePoint {
                x: vec![rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)],
                dcop: [0.0; 2],
            });
            assert!(pool.len() <= 20);
        }
        assert_eq!(pool.len(), 20);
        assert_eq!(pool.seen(), 301);
        assert_eq!(pool.points()[0].x, vec![100.0, 100.0], "the outlier stays");
        // The incremental neighbours equal a recomputation.
        let rebuilt = OnlinePool::from_points(20, &[1.0, 1.0], pool.points().to_vec(), 301);
        assert_eq!(rebuilt, pool);
        // The newest point is kept unless it duplicates one.
        let mut a = pool.clone();
        a.insert(OnlinePoint {
            x: vec![50.0, 50.0],
            dcop: [0.0; 2],
        });
        assert_eq!(a.points().last().unwrap().x, vec![50.0, 50.0]);
    }
}
