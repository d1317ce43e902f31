//! The `crawler` binary: all logic lives in the `coordinator` library.

fn main() -> std::process::ExitCode {
    coordinator::cli::main()
}
