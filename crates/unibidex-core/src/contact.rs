//! Latest-value feeds of contact forces between threads and objects that do not otherwise meet:
//! the simulated cell publishes the environment's force on each arm after every physics step, and
//! a scripted operator that presses by feel reads it (as a person feels a table push back).
//! Publishing and reading never block and never allocate.

use crate::Bimanual;
use crate::slot::SeqSlot;
use std::sync::Arc;

/// One force vector per arm, N, shared by a single writer and any number of readers (cloning the
/// feed shares it).
#[derive(Debug, Clone, Default)]
pub struct ContactFeed(Arc<SeqSlot<6>>);

impl ContactFeed {
    /// A feed nothing has been published on yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Publishes both arms' forces. Only one thread may publish on a feed.
    pub fn publish(&self, f: &Bimanual<[f64; 3]>) {
        let mut w = [0u64; 6];
        for (i, v) in f.left.iter().chain(f.right.iter()).enumerate() {
            w[i] = v.to_bits();
        }
        self.0.write(&w);
    }

    /// The newest forces, or `None` before the first publication (or while a writer kept racing
    /// the reader).
    pub fn latest(&self) -> Option<Bimanual<[f64; 3]>> {
        let (w, version) = self.0.read()?;
        if version == 0 {
            return None;
        }
        let v = |i: usize| [0, 1, 2].map(|k| f64::from_bits(w[i * 3 + k]));
        Some(Bimanual::new(v(0), v(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_published_force_is_read_back_by_every_clone() {
        let feed = ContactFeed::new();
        let reader = feed.clone();
        assert_eq!(reader.latest(), None);
        feed.publish(&Bimanual::new([1.0, -2.0, 3.5], [0.0, 0.0, -40.25]));
        assert_eq!(
            reader.latest(),
            Some(Bimanual::new([1.0, -2.0, 3.5], [0.0, 0.0, -40.25]))
        );
    }
}
