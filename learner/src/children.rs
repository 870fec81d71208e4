//! Child processes that must not outlive the learner process that started them.

use std::process::Command;

/// Makes the child die with this process, even when this one is SIGKILLed and cannot end
/// it: a local actor serves only this run, and would otherwise retry its link for good.
/// The signal follows the thread that spawns the child, so children are spawned from the
/// thread that runs the whole command.
pub fn die_with_this_process(command: &mut Command) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id();
    // SAFETY: between fork and exec the closure calls only prctl and getppid, which are
    // async-signal-safe, and allocates nothing.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died before the call above took effect.
            if libc::getppid() as u32 != parent {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}
