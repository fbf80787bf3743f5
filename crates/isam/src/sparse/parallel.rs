//! How many threads the numeric kernels may use (beyond the paper).
//!
//! Two kernels use a second thread. The numeric phase of the batch Cholesky (paper II-B, the batch
//! steps of IV-A): for the second subtree of its elimination tree, and for half of the updates the
//! subtrees send to the top of the tree (module `split`). And the linearization of every factor
//! of a large graph in a batch iteration or batch step (the second half of the factors; module
//! `solver::batch`). Neither result depends on the number of threads, bit for bit, so this is a
//! setting of speed only. (A back-substitution split over the same subtrees was measured too, and
//! was slower: it streams R once, at one multiply-add per value read, and two threads only share
//! the memory bandwidth; `bench/results.md`.) (Running the COLAMD ordering beside
//! the relinearization of a batch step was measured too, and was not faster: Victoria Park +2.5%,
//! city trees +7%, Manhattan -1%, interleaved medians of 9.)
//!
//! The default is 2 when the machine has more than one core, else 1. The environment variable
//! `ISAM_THREADS` (a positive integer; values above 2 count as 2) or [`set_threads`] overrides
//! it. An `ISAM_THREADS` that is not a positive integer is ignored here, since the library does not
//! print; [`threads_from_environment`] reports it, and the CLI and the Python package do.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicUsize, Ordering};

/// 0 until chosen.
static THREADS: AtomicUsize = AtomicUsize::new(0);

/// `ISAM_THREADS`, if set: its value clamped to 1..=2, or an error naming the value when it is not
/// a positive integer.
pub fn threads_from_environment() -> Result<Option<usize>> {
    let Ok(value) = std::env::var("ISAM_THREADS") else { return Ok(None) };
    match value.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(Some(n.min(2))),
        _ => Err(Error::InvalidParameter {
            name: "ISAM_THREADS",
            message: format!("the environment variable ISAM_THREADS must be a positive integer (1 or 2 threads), got '{value}'"),
        }),
    }
}

/// Threads the kernels use (1 or 2).
pub fn threads() -> usize {
    match THREADS.load(Ordering::Relaxed) {
        0 => {
            let chosen = threads_from_environment()
                .ok()
                .flatten()
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()).min(2));
            // A concurrent set_threads wins over the default.
            match THREADS.compare_exchange(0, chosen, Ordering::Relaxed, Ordering::Relaxed) {
                Ok(_) => chosen,
                Err(set) => set,
            }
        }
        n => n,
    }
}

/// Let the kernels use up to `threads` threads from now on (values above 2 count as 2, 0 as 1;
/// the CLI and Python reject those). The results are the same for every setting.
pub fn set_threads(threads: usize) {
    THREADS.store(threads.clamp(1, 2), Ordering::Relaxed);
}

/// Run `a` and `b`, on two threads when `threads > 1` (`b` on the second; on this one if the
/// operating system refuses a thread), and return both results. A panic in either is passed on.
pub(crate) fn both<A: Send, B: Send>(threads: usize, a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    if threads > 1 {
        // `b` is taken by the helper only if its thread starts; otherwise it runs here.
        let slot = std::sync::Mutex::new(Some(b));
        let take = || slot.lock().ok().and_then(|mut guard| guard.take());
        std::thread::scope(|scope| {
            let spawned = std::thread::Builder::new().spawn_scoped(scope, || take().map(|b| b()));
            let mine = a();
            let theirs = match spawned {
                Ok(helper) => helper.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
                Err(_) => None,
            };
            (mine, theirs.unwrap_or_else(|| take().expect("b has not run")()))
        })
    } else {
        (a(), b())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_runs_each_closure_once_on_one_thread_or_two() {
        for threads in [1, 2] {
            let (a, b) = both(threads, || 1 + 1, || "two".to_string());
            assert_eq!((a, b.as_str()), (2, "two"));
        }
    }

    #[test]
    #[should_panic(expected = "from the helper")]
    fn a_panic_on_the_second_thread_is_passed_on() {
        let _ = both(2, || 0, || -> i32 { panic!("from the helper") });
    }
}
