//! Items in parallel across the cores (rayon), with the error of the first
//! failing item by index (not by finishing order), so that a batch equals the
//! loop of single calls bit for bit; only the order in which items run changes.
//!
//! Parallel work runs in [`process_pool`], not in rayon's global pool: a
//! process forked from one whose global pool had started (a `fork` worker of
//! `plan_many`) would inherit the pool without its threads, which `fork()`
//! does not copy, and its first parallel call would wait for them forever.

use std::sync::{Arc, Mutex, PoisonError};

use rayon::prelude::*;
use rayon::{ThreadPool, ThreadPoolBuilder};

use crate::error::Result;

/// This process's thread pool (one thread per core), built at its first use
/// and again in a forked child, where the parent's pool has no threads.
///
/// Returns None when no thread can be started (the caller then runs in the
/// calling thread, through rayon's global pool).
pub fn process_pool() -> Option<Arc<ThreadPool>> {
    static POOL: Mutex<Option<(u32, Arc<ThreadPool>)>> = Mutex::new(None);
    let pid = std::process::id();
    // The lock is held only to read or replace the slot, never across work.
    let mut slot = POOL.lock().unwrap_or_else(PoisonError::into_inner);
    match slot.as_ref() {
        Some((owner, pool)) if *owner == pid => return Some(pool.clone()),
        // Inherited through fork(): its threads are the parent's. Dropping it
        // would signal threads that do not exist here, so it is leaked.
        Some(_) => std::mem::forget(slot.take()),
        None => {}
    }
    let pool = Arc::new(ThreadPoolBuilder::new().build().ok()?);
    *slot = Some((pid, pool.clone()));
    Some(pool)
}

/// `f` run inside [`process_pool`] (its parallel iterators use that pool).
pub fn in_process_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    match process_pool() {
        Some(pool) => pool.install(f),
        None => f(),
    }
}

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
