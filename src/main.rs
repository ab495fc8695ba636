//! `campaign` binary: parse the command line and hand over to the library.

fn main() -> std::process::ExitCode {
    granular_campaign::cli::main()
}
