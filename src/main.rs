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
    }
    cli::main()
}
