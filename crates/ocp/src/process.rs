//! Process-wide tuning of the libraries under IPOPT: the BLAS's threads, Scotch's threads behind
//! MUMPS's orderings and glibc's allocator. Each is the process's, not one solve's, so a program
//! applies them once at its start with [`tune`] (the `sprintsim` binary's `main` does, and so do
//! the tests and benchmarks that solve); a solve changes none of them.

use std::ffi::{c_int, c_void};

/// The process-wide settings [`tune`] applies. Defaults: BLAS threads left alone, Scotch on one
/// thread, freed memory kept.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProcessTuning {
    /// Threads of the BLAS under MUMPS ([`set_blas_threads`]); `None` leaves whatever is
    /// current (at start, OpenBLAS's one thread per core). On KKT systems of a few thousand rows
    /// threads cost more in hand-offs than they gain; on the paper-sized ones they pay. A study
    /// file's `[ipopt] blas_threads` key ends up here.
    pub blas_threads: Option<usize>,
    /// Threads of the Scotch graph partitioner behind MUMPS's nested-dissection orderings
    /// ([`set_ordering_threads`]). Debian's MUMPS reaches METIS through Scotch's METIS layer,
    /// and Scotch 7 partitions with one thread per core, so the ordering, and with it every
    /// iterate, changed from run to run (`docs/performance.md`). `None` leaves Scotch's default;
    /// default 1: reproducible solves (the ordering is done once per solve, so its cost does not
    /// matter).
    pub ordering_threads: Option<usize>,
    /// Keep the memory MUMPS frees in the process's heap rather than returning it to the
    /// operating system ([`retain_freed_memory`]): MUMPS allocates its factor workspace afresh at
    /// every factorisation, and given back each time it is faulted in again page by page
    /// (`docs/performance.md`). Default true.
    pub retain_freed_memory: bool,
}

impl Default for ProcessTuning {
    fn default() -> Self {
        Self {
            blas_threads: None,
            ordering_threads: Some(1),
            retain_freed_memory: true,
        }
    }
}

/// What [`tune`] changed: each field is whether that setting was asked for and taken.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tuned {
    /// OpenBLAS was found and its thread count set.
    pub blas_threads: bool,
    /// `SCOTCH_PTHREAD_NUMBER` was set (not when the environment already had it).
    pub ordering_threads: bool,
    /// glibc took both allocator settings.
    pub retain_freed_memory: bool,
}

/// Applies `tuning` to the process. Call it once at program start, before other threads run
/// (it writes the process's environment), and before the first solve.
pub fn tune(tuning: &ProcessTuning) -> Tuned {
    Tuned {
        blas_threads: tuning.blas_threads.is_some_and(set_blas_threads),
        ordering_threads: tuning.ordering_threads.is_some_and(set_ordering_threads),
        retain_freed_memory: tuning.retain_freed_memory && retain_freed_memory(),
    }
}

/// Sets OpenBLAS's thread count if the process has OpenBLAS loaded (Debian's IPOPT links the
/// `libblas.so.3` alternative, which may be OpenBLAS or the reference BLAS); returns whether
/// it did. The count stays for every later BLAS call of the process.
pub fn set_blas_threads(threads: usize) -> bool {
    extern "C" {
        fn dlsym(handle: *mut c_void, symbol: *const std::ffi::c_char) -> *mut c_void;
    }
    // glibc's RTLD_DEFAULT: search the global scope of the process.
    const RTLD_DEFAULT: *mut c_void = std::ptr::null_mut();
    // SAFETY: a NUL-terminated name; dlsym only reads it.
    let f = unsafe { dlsym(RTLD_DEFAULT, c"openblas_set_num_threads".as_ptr()) };
    if f.is_null() {
        return false;
    }
    // SAFETY: OpenBLAS exports `void openblas_set_num_threads(int)`.
    let f: extern "C" fn(c_int) = unsafe { std::mem::transmute(f) };
    f(threads.clamp(1, c_int::MAX as usize) as c_int);
    true
}

/// Sets Scotch's thread count (`SCOTCH_PTHREAD_NUMBER`, read when MUMPS orders) unless the
/// environment already has it; returns whether it did. Call it before other threads start
/// (it writes the process's environment).
pub fn set_ordering_threads(threads: usize) -> bool {
    const VAR: &str = "SCOTCH_PTHREAD_NUMBER";
    if std::env::var_os(VAR).is_some() {
        return false;
    }
    // Written at program start, before other threads run ([`tune`]'s contract): nothing reads
    // the environment concurrently.
    std::env::set_var(VAR, threads.max(1).to_string());
    true
}

/// Makes glibc's allocator keep freed memory for reuse: large blocks come from the heap instead
/// of their own `mmap` (`M_MMAP_MAX` 0), and the heap's free top is given back only above
/// 2 GiB (`M_TRIM_THRESHOLD`). Either part alone leaves most page faults: a freed `mmap` block
/// is unmapped at once, and a freed heap top is trimmed. It helps solves on the main thread
/// (as the CLI runs them): glibc gives other threads heaps of 64 MB, and blocks larger than that
/// are mapped on their own whatever the setting. Returns whether both were set (false off glibc,
/// where nothing is changed).
pub fn retain_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: c_int, value: c_int) -> c_int;
        }
        const M_TRIM_THRESHOLD: c_int = -1;
        const M_MMAP_MAX: c_int = -4;
        // SAFETY: mallopt changes glibc's allocation thresholds only; blocks already mapped
        // are still freed correctly.
        unsafe { mallopt(M_MMAP_MAX, 0) == 1 && mallopt(M_TRIM_THRESHOLD, c_int::MAX) == 1 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// [`tune`] for a program without one start, such as a test binary whose tests run on a pool of
/// threads: the first call applies `tuning` (the others wait for it), later calls change nothing
/// and return `None`. Call it before the first solve of every test that solves.
pub fn tune_once(tuning: &ProcessTuning) -> Option<Tuned> {
    static TUNED: std::sync::Once = std::sync::Once::new();
    let mut tuned = None;
    TUNED.call_once(|| tuned = Some(tune(tuning)));
    tuned
}

#[cfg(test)]
mod tests {
    /// glibc reports a refused setting only through mallopt's return value, and a refused one
    /// would leave the page faults in place: both must be taken.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn glibc_takes_both_retention_settings() {
        assert!(super::retain_freed_memory());
    }

    /// Nothing asked, nothing changed.
    #[test]
    fn an_empty_tuning_changes_nothing() {
        let none = super::ProcessTuning {
            blas_threads: None,
            ordering_threads: None,
            retain_freed_memory: false,
        };
        assert_eq!(super::tune(&none), super::Tuned::default());
    }
}
