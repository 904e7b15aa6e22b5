//! A single-writer latest-value slot (a seqlock over atomic words): lock-free and
//! allocation-free for both the writer and the readers.

use std::sync::atomic::{AtomicU64, Ordering, fence};

/// A latest-value slot of `N` 64-bit words with one writer.
#[derive(Debug)]
pub struct SeqSlot<const N: usize> {
    seq: AtomicU64,
    words: [AtomicU64; N],
}

impl<const N: usize> Default for SeqSlot<N> {
    fn default() -> Self {
        Self {
            seq: AtomicU64::new(0),
            words: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

impl<const N: usize> SeqSlot<N> {
    /// Publishes new values. Only one thread may write a slot.
    pub fn write(&self, vals: &[u64; N]) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s.wrapping_add(1), Ordering::Relaxed);
        fence(Ordering::Release);
        for (w, v) in self.words.iter().zip(vals) {
            w.store(*v, Ordering::Relaxed);
        }
        self.seq.store(s.wrapping_add(2), Ordering::Release);
    }

    /// The latest values and their version (0 = never written). Spins only while a write is in
    /// progress (a few nanoseconds).
    pub fn read(&self) -> ([u64; N], u64) {
        loop {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 & 1 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let mut out = [0u64; N];
            for (o, w) in out.iter_mut().zip(&self.words) {
                *o = w.load(Ordering::Relaxed);
            }
            fence(Ordering::Acquire);
            let s2 = self.seq.load(Ordering::Relaxed);
            if s1 == s2 {
                return (out, s1 / 2);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn readers_never_see_torn_values() {
        let slot = Arc::new(SeqSlot::<8>::default());
        let w = slot.clone();
        let writer = std::thread::spawn(move || {
            for i in 1..=200_000u64 {
                w.write(&[i; 8]);
            }
        });
        let mut last = 0;
        while last < 200_000 {
            let (v, _) = slot.read();
            assert!(v.iter().all(|x| *x == v[0]), "torn read {v:?}");
            assert!(v[0] >= last);
            last = v[0];
        }
        writer.join().expect("writer finishes");
    }
}
