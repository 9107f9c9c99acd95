//! The `rpnet-gpu` command line (src/cli/): parses the arguments and runs the command.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Mesa's Vulkan drivers print an error on every start when XDG_RUNTIME_DIR is unset
    // (containers, CI); compute needs no display, so point it at the temp folder.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // Rust ignores SIGPIPE, so printing into a closed pipe (`rpnet-gpu pairs | head -1`)
    // would panic; the default action ends the process quietly, as for any Unix filter.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        // Training stops between steps with a checkpoint (rpnet_gpu::interrupt).
        for sig in [libc::SIGINT, libc::SIGTERM] {
            libc::signal(sig, on_stop_signal as extern "C" fn(libc::c_int) as libc::sighandler_t);
        }
    }
    cli::main()
}

/// Ctrl-C or SIGTERM: a stop request where training can take one, else the signal's
/// default. Either way the next such signal gets the default (ends the process at once).
#[cfg(unix)]
extern "C" fn on_stop_signal(sig: libc::c_int) {
    use rpnet_gpu::interrupt::Signal;
    // Only async-signal-safe calls: atomics, signal(), write(), raise().
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
        match rpnet_gpu::interrupt::take_signal() {
            Signal::Stop => {
                // A step can take a while: say it was heard.
                const HEARD: &[u8] = b"\nstopping after this step with a checkpoint (Ctrl-C again stops at once, losing the steps since the last one)\n";
                libc::write(2, HEARD.as_ptr().cast(), HEARD.len());
            }
            Signal::NothingToKeep => {
                const ENDED: &[u8] = b"\nstopped in this start's first step: no step is lost (the run goes on from its last checkpoint, or starts again with none) and the kernels compiled so far stay in the shader cache\n";
                libc::write(2, ENDED.as_ptr().cast(), ENDED.len());
                libc::raise(sig);
            }
            Signal::Default => {
                libc::raise(sig);
            }
        }
    }
}
