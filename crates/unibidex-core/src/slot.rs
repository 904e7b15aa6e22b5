//! A single-writer, multi-reader latest-value slot (a seqlock over atomic words).
//!
//! Writing and reading never block and never allocate; a reader that races a writer retries,
//! and gives up (returning `None`) after a bounded number of tries, so it cannot spin forever.

use std::sync::atomic::{AtomicU64, Ordering, fence};

/// A latest-value slot of `N` 64-bit words.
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
    /// Stores a new value. Only one thread may write a given slot.
    pub fn write(&self, w: &[u64; N]) {
        let s = self.seq.load(Ordering::Relaxed);
        self.seq.store(s.wrapping_add(1), Ordering::Relaxed);
        fence(Ordering::Release);
        for (slot, v) in self.words.iter().zip(w) {
            slot.store(*v, Ordering::Relaxed);
        }
        self.seq.store(s.wrapping_add(2), Ordering::Release);
    }

    /// The latest value and its version (the number of writes so far), or `None` if a writer
    /// kept racing the reader.
    pub fn read(&self) -> Option<([u64; N], u64)> {
        for _ in 0..64 {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 & 1 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let mut out = [0u64; N];
            for (o, slot) in out.iter_mut().zip(&self.words) {
                *o = slot.load(Ordering::Relaxed);
            }
            fence(Ordering::Acquire);
            let s2 = self.seq.load(Ordering::Relaxed);
            if s1 == s2 {
                return Some((out, s1 / 2));
            }
        }
        None
    }

    /// The number of writes so far.
    pub fn version(&self) -> u64 {
        self.seq.load(Ordering::Acquire) / 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn readers_never_see_torn_values() {
        use std::sync::atomic::AtomicBool;
        let slot = Arc::new(SeqSlot::<8>::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (w, ws) = (slot.clone(), stop.clone());
        // The writer runs until the reader has seen enough (however the threads are scheduled
        // on a loaded machine), yielding now and then so a reader on the same core gets turns.
        let writer = std::thread::spawn(move || {
            let mut i = 0u64;
            while !ws.load(Ordering::Relaxed) && i < 50_000_000 {
                i += 1;
                w.write(&[i; 8]);
                if i.is_multiple_of(256) {
                    std::thread::yield_now();
                }
            }
            i
        });
        let mut seen = 0;
        let t0 = std::time::Instant::now();
        while seen < 10_000 && t0.elapsed() < std::time::Duration::from_secs(20) {
            if let Some((v, _)) = slot.read() {
                assert!(v.iter().all(|x| *x == v[0]), "torn read {v:?}");
                seen += 1;
            }
        }
        stop.store(true, Ordering::Relaxed);
        let last = writer.join().unwrap();
        assert_eq!(slot.read().unwrap(), ([last; 8], last));
        assert!(seen > 0, "no read succeeded while the writer ran");
    }
}
