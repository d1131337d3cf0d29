//! `nudge`: the one binary. Each verb is a thin layer over a library crate;
//! this file parses the command line and turns every failure into a
//! one-line error and a non-zero exit.

mod cli;
mod commands;
mod output;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(err) => return cli::report_parse_error(err),
    };
    init_logs(&cli);
    // One TLS provider for the process, before any connection.
    nudge_service::security::install_crypto_provider();
    match commands::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            output::errln!("error: {err}");
            ExitCode::FAILURE
        }
    }
}

/// Logs go to stderr, each line with a timestamp and a level; RUST_LOG
/// picks what is logged (default: info for the services, warnings for the
/// other verbs), `--log-format json` writes one JSON object per line.
fn init_logs(cli: &cli::Cli) {
    let default = if cli.command.is_service() {
        "info"
    } else {
        "warn"
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match cli.log_format {
        cli::LogFormat::Json => logs
            .json()
            .with_current_span(true)
            .with_span_list(false)
            .init(),
        // Colours only for a terminal: a container's log is a file.
        cli::LogFormat::Text => logs
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .init(),
    }
}
