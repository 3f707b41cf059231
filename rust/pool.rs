//! The thread pool every kernel called from Python runs on: one per process.
//!
//! rayon's global pool is built once per process image. A process forked from one that has
//! used it (Python's `multiprocessing` forks by default on Linux) inherits the pool's state
//! but none of its threads, and its next parallel call waits forever for workers that are
//! not there. The kernels run on a pool of their own instead, built again when the process
//! id is not the one that built it.

use std::sync::{Arc, Mutex};

use rayon::{ThreadPool, ThreadPoolBuilder};

use crate::error::{Error, Result};

static POOL: Mutex<Option<(u32, Arc<ThreadPool>)>> = Mutex::new(None);

/// Runs `work` on this process's pool (rayon's and faer's parallel calls inside it use it).
pub fn install<T: Send>(work: impl FnOnce() -> T + Send) -> Result<T> {
    Ok(pool()?.install(work))
}

fn pool() -> Result<Arc<ThreadPool>> {
    let pid = std::process::id();
    // A panic while the lock was held leaves nothing half-done in it: take it anyway.
    let mut slot = POOL.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((owner, pool)) = slot.as_ref() {
        if *owner == pid {
            return Ok(pool.clone());
        }
    }
    if let Some((_, inherited)) = slot.take() {
        // Its threads are the parent's: dropping it would signal workers that do not exist.
        std::mem::forget(inherited);
    }
    // Thread count as rayon's global pool would have it: RAYON_NUM_THREADS, else the cores.
    let pool = ThreadPoolBuilder::new()
        .thread_name(|i| format!("vcs-kernel-{i}"))
        .build()
        .map(Arc::new)
        .map_err(|e| Error::InvalidArgument(format!("cannot start the kernels' threads: {e}")))?;
    *slot = Some((pid, pool.clone()));
    Ok(pool)
}

#[cfg(test)]
mod tests {
    use rayon::prelude::*;

    #[test]
    fn runs_parallel_work_on_its_own_pool() {
        let sum: u64 = super::install(|| (0..1000u64).into_par_iter().sum()).unwrap();
        assert_eq!(sum, 999 * 1000 / 2);
        let name = super::install(|| std::thread::current().name().map(str::to_owned)).unwrap();
        assert!(name.unwrap().starts_with("vcs-kernel-"));
    }
}
