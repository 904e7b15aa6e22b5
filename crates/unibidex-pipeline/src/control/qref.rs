//! The reference configuration set `Q_ref` and the nearest-pair query of the paper.

use serde::{Deserialize, Serialize};
use unibidex_core::setting::{Range, check};
use unibidex_core::{InvalidSetting, JointVec};

/// One named pair of reference configurations (left, right), rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QRefPair {
    /// A name (e.g. "reach", "handover").
    pub name: String,
    /// Left arm joints, rad.
    pub left: [f64; 7],
    /// Right arm joints, rad.
    pub right: [f64; 7],
}

/// The TOML file form: `[[pair]]` tables.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QRefFile {
    /// The pairs.
    #[serde(rename = "pair", default)]
    pub pairs: Vec<QRefPair>,
}

/// A loaded, fixed `Q_ref` set ready for per-tick queries (no allocation per query).
#[derive(Debug, Clone, PartialEq)]
pub struct QRefSet {
    names: Vec<String>,
    left: Vec<JointVec>,
    right: Vec<JointVec>,
    /// Each pair's 14 joints (left, then right) padded to 16, the layout [`QRefSet::nearest`]
    /// scans.
    stacked: Vec<[f64; 16]>,
}

/// Both arms' joints in the layout of `QRefSet::stacked`.
fn stack(l: &JointVec, r: &JointVec) -> [f64; 16] {
    let mut s = [0.0; 16];
    s[..7].copy_from_slice(l.as_slice());
    s[7..14].copy_from_slice(r.as_slice());
    s
}

/// `|a − b|²` over the 16 stacked entries, with four partial sums (so the squares are added
/// several at a time).
#[inline(always)]
fn squared_distance(a: &[f64; 16], b: &[f64; 16]) -> f64 {
    let mut acc = [0.0f64; 4];
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let d = x - y;
        acc[i % 4] += d * d;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// The nearest pair of a [`QRefSet`], followed from tick to tick with the same result as
/// [`QRefSet::nearest`] (the exact argmin) at a fraction of the cost.
///
/// By the triangle inequality, pair `k`'s distance now is at least its distance at the last full
/// scan minus how far the joints moved since: `|q − p_k| ≥ |q₀ − p_k| − |q − q₀|`. If even the
/// smallest of these bounds over the other pairs exceeds the current distance to the pair found
/// at that scan (by a margin far above the rounding of the three distances), that pair is still
/// the unique nearest and the scan is skipped. Joints move a few milliradians per tick and the
/// pairs are radians apart, so a scan is rare.
#[derive(Debug, Clone, Copy)]
pub struct NearestTracker {
    /// The joints at the last full scan.
    q0: [f64; 16],
    /// The smallest distance from `q0` to a pair other than `best`.
    runner_up: f64,
    best: usize,
    primed: bool,
}

impl Default for NearestTracker {
    fn default() -> Self {
        Self {
            q0: [0.0; 16],
            runner_up: 0.0,
            best: 0,
            primed: false,
        }
    }
}

impl NearestTracker {
    /// Forgets the history: the next query scans every pair.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// The pair of `set` nearest to `(q_l, q_r)`: the same as [`QRefSet::nearest`]. Use one
    /// tracker with one set only.
    pub fn nearest(&mut self, set: &QRefSet, q_l: &JointVec, q_r: &JointVec) -> usize {
        let q = stack(q_l, q_r);
        if self.primed
            && let Some(p) = set.stacked.get(self.best)
        {
            let moved = squared_distance(&q, &self.q0).sqrt();
            let d_best = squared_distance(&q, p).sqrt();
            // Non-finite joints fail the comparison and fall through to the scan.
            if self.runner_up - moved > d_best * (1.0 + 1e-9) + 1e-12 {
                return self.best;
            }
        }
        let (best, runner_up) = set.scan(&q);
        self.q0 = q;
        self.runner_up = runner_up.sqrt();
        self.best = best;
        self.primed = true;
        best
    }
}

/// The default Q_ref set for the built-in dual-xArm7 cell.
pub const DEFAULT_QREF_TOML: &str = include_str!("../../../../config/qref-xarm7-bimanual.toml");

impl QRefSet {
    /// Builds a set from its file form; every value must be finite and the set non-empty.
    pub fn from_file(f: &QRefFile) -> Result<Self, crate::PipelineError> {
        if f.pairs.is_empty() {
            return Err(crate::PipelineError::Config("Q_ref has no pairs"));
        }
        if f.pairs
            .iter()
            .any(|p| p.left.iter().chain(&p.right).any(|v| !v.is_finite()))
        {
            return Err(crate::PipelineError::Config("Q_ref has a non-finite value"));
        }
        let left: Vec<JointVec> = f.pairs.iter().map(|p| JointVec::from(p.left)).collect();
        let right: Vec<JointVec> = f.pairs.iter().map(|p| JointVec::from(p.right)).collect();
        Ok(Self {
            names: f.pairs.iter().map(|p| p.name.clone()).collect(),
            stacked: left.iter().zip(&right).map(|(l, r)| stack(l, r)).collect(),
            left,
            right,
        })
    }

    /// Checks that every joint of every pair lies within the arm's joint limits (a pull toward
    /// an unreachable posture would press the arms into their limits). The key of a bad value
    /// is its place in the file, e.g. `pair[2].left[3]` (pairs and joints counted from 0).
    pub fn check_limits(&self, limits: &unibidex_core::ArmLimits) -> Result<(), InvalidSetting> {
        for (i, (l, r)) in self.left.iter().zip(&self.right).enumerate() {
            for (side, q) in [("left", l), ("right", r)] {
                for j in 0..7 {
                    let range = Range::closed(limits.lower[j], limits.upper[j]).unit("rad");
                    check(&format!("pair[{i}].{side}[{j}]"), q[j], range)?;
                }
            }
        }
        Ok(())
    }

    /// Parses a TOML file's text.
    pub fn from_toml(text: &str) -> Result<Self, crate::PipelineError> {
        let f: QRefFile =
            toml::from_str(text).map_err(|e| crate::PipelineError::QRef(e.to_string()))?;
        Self::from_file(&f)
    }

    /// The default set shipped with the project.
    pub fn default_xarm7() -> Self {
        // The shipped file is checked by a test; a broken build of it is a programming error.
        Self::from_toml(DEFAULT_QREF_TOML).unwrap_or_else(|e| panic!("shipped Q_ref: {e}"))
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.left.len()
    }

    /// Whether the set is empty (never, once built).
    pub fn is_empty(&self) -> bool {
        self.left.is_empty()
    }

    /// Name of pair `k`.
    pub fn name(&self, k: usize) -> &str {
        &self.names[k]
    }

    /// Pair `k`.
    pub fn pair(&self, k: usize) -> (&JointVec, &JointVec) {
        (&self.left[k], &self.right[k])
    }

    /// The paper's argmin: the pair minimising `|q_L^k − q_L|² + |q_R^k − q_R|²` (first on ties).
    pub fn nearest(&self, q_l: &JointVec, q_r: &JointVec) -> usize {
        self.scan(&stack(q_l, q_r)).0
    }

    /// The nearest pair to the stacked joints `q` and the smallest squared distance to any other
    /// pair (infinite with one pair).
    fn scan(&self, q: &[f64; 16]) -> (usize, f64) {
        let mut best = 0;
        let mut best_d = f64::INFINITY;
        let mut runner_up = f64::INFINITY;
        for (k, p) in self.stacked.iter().enumerate() {
            let d = squared_distance(p, q);
            if d < best_d {
                runner_up = best_d;
                best_d = d;
                best = k;
            } else if d < runner_up {
                runner_up = d;
            }
        }
        (best, runner_up)
    }

    /// Every pair with its name, as `(name, both arms' joints)`.
    pub fn named_pairs(&self) -> Vec<(String, unibidex_core::Bimanual<JointVec>)> {
        (0..self.len())
            .map(|k| {
                (
                    self.names[k].clone(),
                    unibidex_core::Bimanual::new(self.left[k], self.right[k]),
                )
            })
            .collect()
    }

    /// The file form of this set.
    pub fn to_file(&self) -> QRefFile {
        QRefFile {
            pairs: (0..self.len())
                .map(|k| QRefPair {
                    name: self.names[k].clone(),
                    left: self.left[k].into(),
                    right: self.right[k].into(),
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_set_loads_with_8_to_12_pairs() {
        let s = QRefSet::default_xarm7();
        assert!((8..=12).contains(&s.len()), "{}", s.len());
    }

    #[test]
    fn nearest_is_the_joint_space_argmin_over_both_arms() {
        let s = QRefSet::default_xarm7();
        for k in 0..s.len() {
            let (l, r) = s.pair(k);
            let l2 = l + JointVec::repeat(0.01);
            assert_eq!(s.nearest(&l2, r), k);
        }
        // Arbitrary queries: the same pair as the plain sum over both arms.
        let mut unit = crate::test_rng(5);
        let mut rnd = || unit() * 6.0;
        for _ in 0..2000 {
            let ql = JointVec::from_fn(|_, _| rnd());
            let qr = JointVec::from_fn(|_, _| rnd());
            let want = (0..s.len())
                .map(|k| {
                    let (l, r) = s.pair(k);
                    ((l - ql).norm_squared() + (r - qr).norm_squared(), k)
                })
                .fold((f64::INFINITY, 0), |b, x| if x.0 < b.0 { x } else { b })
                .1;
            assert_eq!(s.nearest(&ql, &qr), want);
        }
    }

    #[test]
    fn the_tracker_finds_the_argmin_every_tick() {
        let s = QRefSet::default_xarm7();
        let mut t = NearestTracker::default();
        let mut unit = crate::test_rng(11);
        let (mut ql, mut qr) = (*s.pair(0).0, *s.pair(0).1);
        let mut skipped = 0;
        for tick in 0..20_000 {
            // A random walk of a few milliradians per tick, with occasional jumps, passes
            // midway between pairs (ties), NaN joints and resets.
            for i in 0..7 {
                ql[i] += 0.004 * unit();
                qr[i] += 0.004 * unit();
            }
            if tick % 1500 == 700 {
                ql = JointVec::from_fn(|_, _| unit() * 3.0);
            }
            if tick % 2000 == 1000 {
                let (a, b) = (s.pair(1), s.pair(2));
                ql = (a.0 + b.0) * 0.5;
                qr = (a.1 + b.1) * 0.5;
            }
            let mut query = ql;
            if tick % 3000 == 5 {
                query[3] = f64::NAN;
            }
            if tick % 5000 == 17 {
                t.reset();
            }
            let before = t.primed;
            let want = s.nearest(&query, &qr);
            let got = t.nearest(&s, &query, &qr);
            assert_eq!(got, want, "tick {tick}");
            if before && t.q0 != stack(&query, &qr) {
                skipped += 1;
            }
        }
        // The point of the tracker: most ticks need no scan.
        assert!(skipped > 15_000, "{skipped} ticks skipped the scan");
    }

    #[test]
    fn bad_files_are_refused() {
        assert!(QRefSet::from_toml("").is_err());
        assert!(
            QRefSet::from_toml("[[pair]]\nname='a'\nleft=[0,0,0]\nright=[0,0,0,0,0,0,0]").is_err()
        );
        assert!(
            QRefSet::from_toml(
                "[[pair]]\nname='a'\nleft=[0,0,0,0,0,0,0]\nright=[0,0,0,0,0,0,0]\nextra=1"
            )
            .is_err()
        );
    }
}
