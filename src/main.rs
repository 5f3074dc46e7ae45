//! The `trial` binary: everything is in the library; see `trial --help`.

fn main() -> std::process::ExitCode {
    trial::cli::main()
}
