//! The binaries' logging (`tracing`), one set-up for all: to stderr, filtered by `RUST_LOG`
//! (or a per-binary default), as text or as JSON lines (`--log-format json`, one object per
//! event with its time, level, target and fields, for log shippers: journald's and Vector's
//! JSON parsers, Loki, Elasticsearch). Colour codes only when stderr is a terminal, so that a
//! file, a pipe or the journal get plain text.

use std::io::IsTerminal;
use tracing_subscriber::EnvFilter;

/// `--log-format`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines (coloured on a terminal).
    #[default]
    Text,
    /// One JSON object per line.
    Json,
}

/// Installs the global subscriber: `RUST_LOG` if set (and valid), else `default_filter`.
pub fn init(format: LogFormat, default_filter: &str) {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_filter));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.with_ansi(std::io::stderr().is_terminal()).init(),
        LogFormat::Json => builder
            .json()
            .flatten_event(true)
            .with_current_span(false)
            .init(),
    }
}

/// Reports a fatal error on stderr: a plain `error: …` line, or with [`LogFormat::Json`] an
/// `ERROR` event, so that a log shipper's stream stays JSON.
pub fn fatal(format: LogFormat, error: &dyn std::fmt::Display) {
    match format {
        LogFormat::Text => eprintln!("error: {error}"),
        LogFormat::Json => tracing::error!("{error}"),
    }
}
