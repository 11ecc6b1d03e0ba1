//! The `naohrl` binary: parse, dispatch, print the error chain with an exit status.

use clap::Parser;

fn main() {
    let cli = naohrl::cli::Cli::parse();
    if let Err(error) = naohrl::cli::run(cli) {
        eprintln!("error: {error:#}");
        std::process::exit(naohrl::commands::exit_status(&error));
    }
}
