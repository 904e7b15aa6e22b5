//! Recording a `Q_ref` set: taking pairs of both arms' joint configurations on a trigger,
//! checking each against the joint limits, and writing the TOML file.
//!
//! This is the one code path every recording goes through: `unibidex calibrate` (a person with a
//! live device, or the scripted leader) and the evaluation suite's simulated operator, which
//! records each task's set before running it. A recorder is fed the control loop's
//! [`CycleRecord`]s; the caller decides *when* a pair is taken (a button, a pedal, a script) and
//! calls [`QRefRecorder::take`] with that tick's record.

use super::qref::{QRefFile, QRefPair, QRefSet};
use std::path::Path;
use unibidex_core::{ArmLimits, CycleRecord, InvalidSetting};

/// Why a pair was not taken, or a set could not be finished or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum QRefRecordError {
    /// A pair asked for by a person is taken only while both arms follow the device.
    #[error("both arms must follow the device (engaged) when a pair is taken")]
    NotEngaged,
    /// A joint of the pair lies outside the arm's joint limits (the key names the joint, e.g.
    /// `pair[3].left[5]`).
    #[error("the pair is outside the joint limits: {0}")]
    OutsideLimits(InvalidSetting),
    /// The set already holds the number of pairs asked for.
    #[error("all {0} pairs asked for are already taken")]
    Full(usize),
    /// No pair was taken.
    #[error("no reference pair was taken")]
    Empty,
    /// The pairs do not make a valid `Q_ref` set.
    #[error(transparent)]
    Set(#[from] crate::PipelineError),
    /// The set could not be written as TOML.
    #[error("writing the Q_ref TOML: {0}")]
    Toml(String),
    /// The file could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// Takes reference pairs from the control loop's cycle records.
#[derive(Debug, Clone)]
pub struct QRefRecorder {
    limits: ArmLimits,
    want: usize,
    pairs: Vec<QRefPair>,
}

impl QRefRecorder {
    /// A recorder that takes up to `want` pairs, each within `limits` (the followers' joint
    /// limits, e.g. [`crate::pipeline::arm_limits`] of the follower model).
    pub fn new(limits: ArmLimits, want: usize) -> Self {
        Self {
            limits,
            want,
            pairs: Vec::with_capacity(want.min(1000)),
        }
    }

    /// Takes the followers' joints of `rec` (the state the tick started from) as pair `name`.
    /// With `require_engaged` (a pair a person asks for) it is refused unless both arms are
    /// engaged; a pair outside the joint limits is always refused, and so is one beyond the
    /// number asked for. On success returns the number of pairs taken so far.
    pub fn take(
        &mut self,
        rec: &CycleRecord,
        name: impl Into<String>,
        require_engaged: bool,
    ) -> Result<usize, QRefRecordError> {
        if self.is_full() {
            return Err(QRefRecordError::Full(self.want));
        }
        if require_engaged && !(rec.arms.left.engaged && rec.arms.right.engaged) {
            return Err(QRefRecordError::NotEngaged);
        }
        let pair = QRefPair {
            name: name.into(),
            left: rec.arms.left.state.q.into(),
            right: rec.arms.right.state.q.into(),
        };
        // Checked as the set it joins, so a bad joint is named by its place in the file.
        let mut file = QRefFile {
            pairs: self.pairs.clone(),
        };
        file.pairs.push(pair);
        QRefSet::from_file(&file)?
            .check_limits(&self.limits)
            .map_err(QRefRecordError::OutsideLimits)?;
        self.pairs = file.pairs;
        tracing::info!(pairs = self.pairs.len(), "reference pair taken");
        Ok(self.pairs.len())
    }

    /// Takes back the last pair taken (`None` when there is none).
    pub fn undo(&mut self) -> Option<QRefPair> {
        self.pairs.pop()
    }

    /// The pairs taken so far, in order.
    pub fn pairs(&self) -> &[QRefPair] {
        &self.pairs
    }

    /// Number of pairs taken so far.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether no pair was taken yet.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The number of pairs asked for.
    pub fn wanted(&self) -> usize {
        self.want
    }

    /// Whether every pair asked for is taken.
    pub fn is_full(&self) -> bool {
        self.pairs.len() >= self.want
    }

    /// The recorded set in its file form, checked to load as a `Q_ref` set within the joint
    /// limits (what `--config`'s `qref = …` will load).
    pub fn finish(&self) -> Result<QRefFile, QRefRecordError> {
        if self.pairs.is_empty() {
            return Err(QRefRecordError::Empty);
        }
        let file = QRefFile {
            pairs: self.pairs.clone(),
        };
        QRefSet::from_file(&file)?
            .check_limits(&self.limits)
            .map_err(QRefRecordError::OutsideLimits)?;
        Ok(file)
    }
}

/// The text of a `Q_ref` file: a comment line saying what recorded it (`by`, e.g.
/// "`unibidex calibrate`") and the `[[pair]]` tables.
pub fn qref_toml(file: &QRefFile, by: &str) -> Result<String, QRefRecordError> {
    let body = toml::to_string(file).map_err(|e| QRefRecordError::Toml(e.to_string()))?;
    Ok(format!(
        "# Q_ref recorded by {by} ({} pairs)\n{body}",
        file.pairs.len()
    ))
}

/// Writes `file` to `path` as [`qref_toml`] text.
pub fn write_qref(path: &Path, file: &QRefFile, by: &str) -> Result<(), QRefRecordError> {
    let text = qref_toml(file, by)?;
    std::fs::write(path, text).map_err(|source| QRefRecordError::Io {
        path: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_core::JointVec;

    fn limits() -> ArmLimits {
        ArmLimits {
            lower: JointVec::repeat(-1.0),
            upper: JointVec::repeat(1.0),
            velocity: JointVec::repeat(1.0),
            acceleration: JointVec::repeat(1.0),
            effort: JointVec::repeat(1.0),
        }
    }

    fn record(q: f64, engaged: bool) -> CycleRecord {
        let mut r = CycleRecord::default();
        for a in [&mut r.arms.left, &mut r.arms.right] {
            a.state.q = JointVec::repeat(q);
            a.engaged = engaged;
        }
        r
    }

    #[test]
    fn takes_checks_and_writes_a_loadable_file() {
        let mut r = QRefRecorder::new(limits(), 2);
        assert!(matches!(r.finish(), Err(QRefRecordError::Empty)));
        assert!(matches!(
            r.take(&record(0.1, false), "a", true),
            Err(QRefRecordError::NotEngaged)
        ));
        assert_eq!(r.take(&record(0.1, false), "a", false).ok(), Some(1));
        match r.take(&record(1.5, true), "b", true) {
            Err(QRefRecordError::OutsideLimits(e)) => assert_eq!(e.key(), "pair[1].left[0]"),
            other => panic!("expected a limits refusal, got {other:?}"),
        }
        assert_eq!(r.take(&record(-0.2, true), "b", true).ok(), Some(2));
        assert!(matches!(
            r.take(&record(0.0, true), "c", true),
            Err(QRefRecordError::Full(2))
        ));
        assert_eq!(r.undo().map(|p| p.name), Some("b".to_string()));
        assert_eq!(r.take(&record(-0.3, true), "b", true).ok(), Some(2));
        let file = r.finish().expect("a valid set");
        let text = qref_toml(&file, "a test").expect("toml");
        assert!(text.starts_with("# Q_ref recorded by a test (2 pairs)\n"));
        let set = QRefSet::from_toml(&text).expect("loads back");
        assert_eq!(set.to_file(), file);
    }
}
