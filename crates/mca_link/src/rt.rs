//! SCHED_FIFO for the data-plane threads: the calling thread (as the core's tick thread),
//! or other threads of this process by their kernel thread id (one libc call each).
#![allow(unsafe_code)] // reason: libc FFI (sched_setscheduler, gettid); arguments are valid locals.

/// SCHED_FIFO at `priority` for the calling thread; Err(errno) when not permitted.
pub fn raise_current(priority: i32) -> Result<(), i32> {
    mca_core::engine::set_fifo_priority(priority)
}

/// SCHED_FIFO at `priority` for the thread `tid` of this process; Err(errno) when refused.
pub fn raise_thread(tid: i32, priority: i32) -> Result<(), i32> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; a stale tid only makes the call fail (ESRCH).
    let rc = unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error()
            .raw_os_error()
            .unwrap_or(libc::EPERM))
    }
}

/// The kernel id of the calling thread.
pub fn current_tid() -> i32 {
    // SAFETY: gettid has no arguments and cannot fail.
    unsafe { libc::gettid() }
}

/// The kernel ids of this process's threads now.
pub fn thread_ids() -> Vec<i32> {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect()
}
