//! Items in parallel across the cores (rayon), with the error of the first
//! failing item by index (not by finishing order), so that a batch equals the
//! loop of single calls bit for bit; only the order in which items run changes.

use rayon::prelude::*;

use crate::error::Result;

/// `f` on every item, in parallel; the results in item order, or the first
/// error by item index.
pub fn map_parallel<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T) -> Result<R> + Sync + Send,
) -> Result<Vec<R>> {
    items
        .par_iter()
        .map(f)
        .collect::<Vec<_>>()
        .into_iter()
        .collect()
}
