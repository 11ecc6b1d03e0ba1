//! The `naohrl` binary: parse, dispatch, print the error chain with an exit status (and
//! with `--json`, the error as a JSON object on stdout).

fn main() {
    let cli = match naohrl::cli::Cli::try_parse_args(std::env::args_os()) {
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
            let line = naohrl::cli::one_line_usage_error(&error);
            fail(&line, error.exit_code());
        }
    };
    if let Err(error) = naohrl::cli::run(cli) {
        fail(
            &format!("error: {error:#}"),
            naohrl::commands::exit_status(&error),
        );
    }
}

/// Prints the error line on stderr (and, with `--json`, as a JSON object on stdout, which
/// is what a script reads) and exits with `status`.
fn fail(line: &str, status: i32) -> ! {
    eprintln!("{line}");
    if std::env::args_os().any(|a| a == "--json") {
        use std::io::Write;
        let message = line.strip_prefix("error: ").unwrap_or(line);
        let value = serde_json::json!({ "error": message, "exit_status": status });
        // Stdout may be what failed: nothing more to say then.
        let _ = writeln!(std::io::stdout(), "{value}");
    }
    std::process::exit(status);
}
