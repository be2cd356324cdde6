//! The caller-held hint of the neighbour-confined lookups and updates.

use super::output::NO_HINT;

/// Where the previous lookup or update of each output ended: the most activated field.
///
/// [`Lwpr::predict_with`](crate::Lwpr::predict_with) and
/// [`Lwpr::update_with`](crate::Lwpr::update_with) start their search for the active fields
/// there and visit only its neighbourhood when that provably finds every active field
/// (see [`Lwpr::enable_neighbours`](crate::Lwpr::enable_neighbours)); otherwise they scan all
/// fields. Either way the result is bit for bit that of `predict` / `update`. A cursor is
/// only a hint: one kept across pruning, across snapshots of a model or even from another
/// model is safe (it costs at most one exhaustive scan). Keep one cursor per thread.
///
/// ```
/// use lwl::{LwprParams, lwpr::Cursor};
/// let mut model = LwprParams::new(1, 1).init_d(20.0).build().unwrap();
/// model.enable_neighbours();
/// let (mut cur, mut yp) = (Cursor::new(1), [0.0]);
/// for i in 0..2000 {
///     let x = (i % 200) as f64 / 100.0 - 1.0;
///     model.update_with(&[x], &[x.sin()], &mut cur, &mut yp).unwrap();
/// }
/// let (mut y, mut y_ref) = ([0.0], [0.0]);
/// model.predict_with(&[0.5], &mut cur, &mut y).unwrap();
/// model.predict(&[0.5], &mut y_ref).unwrap();
/// assert_eq!(y, y_ref);
/// assert!(cur.confined() > 0);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cursor {
    pub(crate) hints: Vec<usize>,
    pub(crate) confined: u64,
    pub(crate) exhaustive: u64,
}

impl Cursor {
    /// A cursor for a model with `n_out` outputs, with no hint yet.
    pub fn new(n_out: usize) -> Self {
        Cursor { hints: vec![NO_HINT; n_out], confined: 0, exhaustive: 0 }
    }

    /// Forgets the hints (the next call scans exhaustively); keeps the counters.
    pub fn reset(&mut self) {
        self.hints.iter_mut().for_each(|h| *h = NO_HINT);
    }

    /// Per-output searches that were confined to a neighbourhood.
    pub fn confined(&self) -> u64 {
        self.confined
    }

    /// Per-output searches that scanned every field (no usable hint).
    pub fn exhaustive(&self) -> u64 {
        self.exhaustive
    }

    /// Makes the cursor fit `n_out` outputs (a cursor of the wrong size is reset).
    pub(crate) fn fit(&mut self, n_out: usize) {
        if self.hints.len() != n_out {
            self.hints = vec![NO_HINT; n_out];
        }
    }

    pub(crate) fn count(&mut self, confined: bool) {
        if confined {
            self.confined += 1;
        } else {
            self.exhaustive += 1;
        }
    }
}
