//! How many threads the numeric kernels may use (beyond the paper).
//!
//! Only the numeric phase of the batch Cholesky (paper II-B, the batch steps of IV-A) uses a
//! second thread, for the second subtree of its elimination tree (module `split`). Its result does
//! not depend on the number of threads, bit for bit, so this is a setting of speed only. (Running
//! the COLAMD ordering beside the relinearization of a batch step was measured too, and was not
//! faster: Victoria Park +2.5%, city trees +7%, Manhattan -1%, interleaved medians of 9.) The
//! default is 2 when the machine has more than one core, else 1; the environment variable
//! `ISAM_THREADS` or [`set_threads`] overrides it.

use std::sync::atomic::{AtomicUsize, Ordering};

/// 0 until chosen.
static THREADS: AtomicUsize = AtomicUsize::new(0);

/// Threads the kernels use (1 or 2).
pub fn threads() -> usize {
    match THREADS.load(Ordering::Relaxed) {
        0 => {
            let chosen = std::env::var("ISAM_THREADS")
                .ok()
                .and_then(|v| v.trim().parse::<usize>().ok())
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
                .clamp(1, 2);
            THREADS.store(chosen, Ordering::Relaxed);
            chosen
        }
        n => n,
    }
}

/// Let the kernels use up to `threads` threads from now on (values above 2 count as 2, 0 as 1).
/// The results are the same for every setting.
pub fn set_threads(threads: usize) {
    THREADS.store(threads.clamp(1, 2), Ordering::Relaxed);
}

/// Run `a` and `b`, on two threads when [`threads`] allows (`b` on the second), and return both
/// results. A panic in either is passed on.
pub(crate) fn both<A: Send, B: Send>(a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    if threads() > 1 {
        std::thread::scope(|scope| {
            let helper = scope.spawn(b);
            let mine = a();
            (mine, helper.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
        })
    } else {
        (a(), b())
    }
}
