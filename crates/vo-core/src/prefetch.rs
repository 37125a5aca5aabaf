//! A cache prefetch hint for the odometry's scattered reads.
//!
//! Why: the window's residuals read spots of several keyframes' intensity planes (together
//! more than the core's caches) and each point's residual list from the heap; measured, the
//! first load of a sample waited for memory for a fifth of a residual's time. Asking for the
//! next residuals' lines while the current one is computed hides most of that wait. A hint
//! changes no value, so results stay bit for bit the same.

/// Asks the CPU to bring the cache line holding `items[index]` closer (nothing when `index`
/// is outside `items`, or on targets without a prefetch instruction here).
#[inline(always)]
pub fn prefetch<T>(items: &[T], index: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(item) = items.get(index) {
        // SAFETY: `_mm_prefetch` is a hint: it reads nothing architecturally and cannot fault
        // (and the pointer is to an element of a live slice anyway). SSE, which provides it,
        // is part of the x86-64 baseline.
        #[allow(unsafe_code)]
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                std::ptr::from_ref(item).cast(),
            );
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (items, index);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefetch_accepts_any_index() {
        let v = vec![1.0f32; 100];
        prefetch(&v, 0);
        prefetch(&v, 99);
        prefetch(&v, 100);
        prefetch(&v, usize::MAX);
        prefetch::<f32>(&[], 0);
        assert!(v.iter().all(|&x| x == 1.0));
    }
}
