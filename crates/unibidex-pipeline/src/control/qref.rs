//! The reference configuration set `Q_ref` and the nearest-pair query of the paper.

use serde::{Deserialize, Serialize};
use unibidex_core::JointVec;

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
        let q = stack(q_l, q_r);
        let mut best = 0;
        let mut best_d = f64::INFINITY;
        for (k, p) in self.stacked.iter().enumerate() {
            // Four partial sums, so the squares are added several at a time.
            let mut acc = [0.0f64; 4];
            for (i, (a, b)) in p.iter().zip(&q).enumerate() {
                let d = a - b;
                acc[i % 4] += d * d;
            }
            let d = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            if d < best_d {
                best_d = d;
                best = k;
            }
        }
        best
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
