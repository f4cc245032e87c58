//! Per-thread workspaces for user functions.
//!
//! [`OcpFunctions`](crate::OcpFunctions) methods take `&self` and run on the evaluation threads
//! for `f64` and for dual numbers, so a problem that needs scratch (a multibody `Data<T>`, say)
//! keeps one per thread and scalar type here instead of allocating per point. A problem takes a
//! [`WorkspaceId`] once and asks [`with_thread_workspace`] for its scratch of type `W`.

use std::any::Any;
use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

/// Workspaces kept per thread (f64 and one dual type for each of a few live problems); the
/// oldest is dropped past this.
const POOL_SIZE: usize = 8;

thread_local! {
    static POOL: RefCell<Vec<(u64, Box<dyn Any>)>> = const { RefCell::new(Vec::new()) };
}

static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// Identifies one problem's workspaces in every thread's pool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorkspaceId(u64);

impl WorkspaceId {
    /// A fresh id, distinct from every other in the process.
    pub fn new() -> Self {
        Self(NEXT_ID.fetch_add(1, Ordering::Relaxed))
    }
}

impl Default for WorkspaceId {
    fn default() -> Self {
        Self::new()
    }
}

/// Runs `f` on this thread's workspace of type `W` for `id`, made by `make` on first use.
pub fn with_thread_workspace<W: 'static, R>(
    id: WorkspaceId,
    make: impl FnOnce() -> W,
    f: impl FnOnce(&mut W) -> R,
) -> R {
    POOL.with(|pool| {
        let mut pool = pool.borrow_mut();
        let slot = match pool.iter().position(|(k, w)| *k == id.0 && w.is::<W>()) {
            Some(k) => k,
            None => {
                if pool.len() >= POOL_SIZE {
                    pool.remove(0);
                }
                pool.push((id.0, Box::new(make())));
                pool.len() - 1
            }
        };
        let ws = pool[slot]
            .1
            .downcast_mut::<W>()
            .expect("slot holds this type (checked by `is`)");
        f(ws)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One workspace per (id, type), made once and then reused.
    #[test]
    fn workspaces_are_made_once_per_id_and_type() {
        let (a, b) = (WorkspaceId::new(), WorkspaceId::new());
        let mut made = 0;
        for _ in 0..3 {
            with_thread_workspace(
                a,
                || {
                    made += 1;
                    vec![0.0f64; 4]
                },
                |w| w[0] += 1.0,
            );
        }
        assert_eq!(made, 1);
        with_thread_workspace(a, || vec![0.0f64; 4], |w| assert_eq!(w[0], 3.0));
        with_thread_workspace(b, || vec![7.0f64; 4], |w| assert_eq!(w[0], 7.0));
        with_thread_workspace(a, || vec![0u8; 1], |w| assert_eq!(w.len(), 1));
    }
}
