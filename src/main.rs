//! The `naohrl` binary: parse, dispatch, print the error chain with an exit status.

use clap::Parser;

fn main() {
    let cli = match naohrl::cli::Cli::try_parse() {
        Ok(cli) => cli,
        // --help, --version, and the help shown when no command is given.
        Err(error)
            if !error.use_stderr()
                || error.kind()
                    == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            error.exit()
        }
        Err(error) => {
            eprintln!("{}", naohrl::cli::one_line_usage_error(&error));
            std::process::exit(error.exit_code());
        }
    };
    if let Err(error) = naohrl::cli::run(cli) {
        eprintln!("error: {error:#}");
        std::process::exit(naohrl::commands::exit_status(&error));
    }
}
