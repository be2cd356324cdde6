//! A learner thread beside controller threads: the learner owns the model and publishes
//! immutable snapshots; readers predict from the latest snapshot without locks.
//!
//! * **No locks, no torn reads.** A snapshot is an `Arc<Snapshot<M>>` held in an
//!   [`arc_swap::ArcSwap`]: [`Reader::snapshot`] is a lock-free atomic load (no mutex, no
//!   waiting for the learner), and the snapshot it returns is never mutated, so a reader
//!   sees the model exactly as it was at one publish point.
//! * **A prediction never waits for an update.** The learner updates its private model;
//!   only publishing (an atomic pointer swap after a clone made on the learner's thread)
//!   touches shared state.
//! * **Nobody frees a model on the reader side.** Retired snapshots stay referenced by the
//!   publisher until every reader has let go, and are freed on the learner's thread, so a
//!   controller thread never pays for deallocating a model.
//! * **Staleness.** The learner publishes after every `every_updates` updates or when
//!   `every` has elapsed since the last publish, whichever comes first (checked after each
//!   update). A snapshot therefore lags the learner's model by at most
//!   `min(every_updates, updates in every + one update)` samples, and in time by at most
//!   `every` plus the duration of one update plus one clone (the clone is what publishing
//!   costs; `lwl bench realtime` measures it).
//!
//! ```
//! use lwl::{LwprParams, realtime::Publisher};
//! use std::time::Duration;
//! let model = LwprParams::new(1, 1).init_d(20.0).build().unwrap();
//! let mut publisher = Publisher::new(model, 100, Duration::from_millis(5));
//! let reader = publisher.reader();
//! let controller = std::thread::spawn(move || {
//!     let mut y = [0.0];
//!     for _ in 0..1000 {
//!         let snap = reader.snapshot();
//!         snap.model.predict(&[0.3], &mut y).unwrap();
//!     }
//!     reader.snapshot().version
//! });
//! let mut yp = [0.0];
//! for i in 0..2000 {
//!     let x = (i % 200) as f64 / 100.0 - 1.0;
//!     publisher.learn(|m| m.update(&[x], &[x.sin()], &mut yp)).unwrap();
//! }
//! publisher.publish();
//! assert!(controller.join().unwrap() <= publisher.version());
//! ```

use arc_swap::{ArcSwap, Guard};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A published, immutable model.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot<M> {
    /// The model as it was when published.
    pub model: M,
    /// Publish counter: 0 for the initial model, then 1, 2, ...
    pub version: u64,
    /// Updates the learner had made (through [`Publisher::learn`]) when this was published.
    pub updates: u64,
}

/// The learner's side: owns the model, publishes snapshots of it.
#[derive(Debug)]
pub struct Publisher<M> {
    model: M,
    shared: Arc<ArcSwap<Snapshot<M>>>,
    retired: Vec<Arc<Snapshot<M>>>,
    every_updates: u64,
    every: Duration,
    since_publish: u64,
    last_publish: Instant,
    version: u64,
    updates: u64,
    last_clone: Duration,
}

impl<M: Clone + Send + Sync> Publisher<M> {
    /// Publishes `model` as version 0 and will republish after every `every_updates`
    /// updates (0: never by count) or once `every` has elapsed since the last publish.
    pub fn new(model: M, every_updates: u64, every: Duration) -> Self {
        let first = Arc::new(Snapshot { model: model.clone(), version: 0, updates: 0 });
        Publisher {
            model,
            shared: Arc::new(ArcSwap::new(first)),
            retired: Vec::new(),
            every_updates,
            every,
            since_publish: 0,
            last_publish: Instant::now(),
            version: 0,
            updates: 0,
            last_clone: Duration::ZERO,
        }
    }

    /// A handle for a reader thread (cheap; make one per thread or clone it).
    pub fn reader(&self) -> Reader<M> {
        Reader { shared: Arc::clone(&self.shared) }
    }

    /// The learner's private model (reading it does not publish anything).
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Applies one update `f` to the private model, then publishes if the policy says so.
    /// Returns what `f` returns.
    pub fn learn<R>(&mut self, f: impl FnOnce(&mut M) -> R) -> R {
        let r = f(&mut self.model);
        self.updates += 1;
        self.since_publish += 1;
        if (self.every_updates > 0 && self.since_publish >= self.every_updates)
            || self.last_publish.elapsed() >= self.every
        {
            self.publish();
        }
        r
    }

    /// Publishes the current model now (clone on this thread, then an atomic swap).
    pub fn publish(&mut self) {
        let start = Instant::now();
        let model = self.model.clone();
        self.last_clone = start.elapsed();
        self.version += 1;
        let snap = Arc::new(Snapshot { model, version: self.version, updates: self.updates });
        let old = self.shared.swap(snap);
        self.retired.push(old);
        // Free the retired snapshots no reader holds any more (we hold the last reference).
        self.retired.retain(|s| Arc::strong_count(s) > 1);
        self.since_publish = 0;
        self.last_publish = Instant::now();
    }

    /// Version of the latest published snapshot.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// How long the last publish spent cloning the model.
    pub fn last_clone_time(&self) -> Duration {
        self.last_clone
    }

    /// Retired snapshots still held by readers (freed by a later publish).
    pub fn retired(&self) -> usize {
        self.retired.len()
    }

    /// Takes the model back (readers keep the last published snapshot).
    pub fn into_model(self) -> M {
        self.model
    }
}

/// A controller's side: lock-free access to the latest snapshot.
#[derive(Debug)]
pub struct Reader<M> {
    shared: Arc<ArcSwap<Snapshot<M>>>,
}

impl<M> Clone for Reader<M> {
    fn clone(&self) -> Self {
        Reader { shared: Arc::clone(&self.shared) }
    }
}

impl<M> Reader<M> {
    /// The latest snapshot: a lock-free load. Hold the guard for the duration of one
    /// lookup (or a control cycle), not for long: while it is held, that snapshot stays
    /// alive.
    #[inline]
    pub fn snapshot(&self) -> Guard<Arc<Snapshot<M>>> {
        self.shared.load()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Lwpr, LwprParams};
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    fn stream(n: usize, seed: u64) -> Vec<([f64; 2], [f64; 1])> {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let x: [f64; 2] = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
                (x, [(3.0f64 * x[0]).sin() * x[1]])
            })
            .collect()
    }

    const QUERIES: [[f64; 2]; 3] = [[0.1, 0.2], [-0.5, 0.7], [0.9, -0.9]];

    fn predictions(m: &Lwpr) -> Vec<u64> {
        let mut y = [0.0];
        QUERIES
            .iter()
            .map(|q| {
                m.predict(q, &mut y).unwrap();
                y[0].to_bits()
            })
            .collect()
    }

    #[test]
    fn readers_always_see_the_model_of_some_publish_point() {
        let every = 25;
        let data = stream(3000, 5);
        let model = LwprParams::new(2, 1).init_d(30.0).build().unwrap();
        // Replay: the model's predictions after each multiple of `every` updates.
        let mut reference = vec![predictions(&model)];
        let mut replay = model.clone();
        let mut yp = [0.0];
        for (i, (x, y)) in data.iter().enumerate() {
            replay.update(x, y, &mut yp).unwrap();
            if (i + 1) % every == 0 {
                reference.push(predictions(&replay));
            }
        }
        // Time-based publishing off (an hour), so versions map to update counts.
        let mut publisher = Publisher::new(model, every as u64, Duration::from_secs(3600));
        let readers: Vec<_> = (0..2)
            .map(|_| {
                let reader = publisher.reader();
                std::thread::spawn(move || {
                    let mut seen = Vec::new();
                    let mut last = 0;
                    loop {
                        let snap = reader.snapshot();
                        assert!(snap.version >= last, "versions went back");
                        last = snap.version;
                        assert_eq!(snap.updates, snap.version * every as u64);
                        seen.push((snap.version, predictions(&snap.model)));
                        if snap.version as usize == 3000 / every {
                            return seen;
                        }
                    }
                })
            })
            .collect();
        for (x, y) in &data {
            publisher.learn(|m| m.update(x, y, &mut yp)).unwrap();
            // Give the readers time to see many versions (timing is not asserted).
            std::thread::sleep(Duration::from_micros(30));
        }
        assert_eq!(publisher.version() as usize, 3000 / every);
        for r in readers {
            let seen = r.join().unwrap();
            let distinct: std::collections::BTreeSet<u64> = seen.iter().map(|s| s.0).collect();
            assert!(distinct.len() > 2, "the reader saw too few versions to test anything");
            for (v, p) in seen {
                assert_eq!(
                    p, reference[v as usize],
                    "snapshot {v} is not the model at its publish point"
                );
            }
        }
    }

    #[test]
    fn time_based_publishing_and_retirement() {
        let model = LwprParams::new(2, 1).build().unwrap();
        let mut publisher = Publisher::new(model, 0, Duration::ZERO);
        let reader = publisher.reader();
        let held = reader.snapshot_full_for_test();
        let mut yp = [0.0];
        publisher.learn(|m| m.update(&[0.0, 0.0], &[1.0], &mut yp)).unwrap();
        // `every = 0`: every update publishes.
        assert_eq!(publisher.version(), 1);
        assert_eq!(publisher.retired(), 1, "a snapshot held by a reader is kept");
        drop(held);
        publisher.learn(|m| m.update(&[0.1, 0.0], &[1.0], &mut yp)).unwrap();
        assert_eq!(publisher.version(), 2);
        assert_eq!(publisher.retired(), 0, "released snapshots are freed by the publisher");
        assert_eq!(reader.snapshot().updates, 2);
        assert_eq!(&reader.snapshot().model, publisher.model());
    }

    impl<M> Reader<M> {
        fn snapshot_full_for_test(&self) -> Arc<Snapshot<M>> {
            self.shared.load_full()
        }
    }

    #[test]
    fn publisher_and_reader_are_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<Publisher<Lwpr>>();
        check::<Reader<Lwpr>>();
    }
}
