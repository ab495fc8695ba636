//! The log filter chosen from `-q`/`-v` and RUST_LOG, and the logger that
//! writes to standard error.

/// `-v`: debug messages from the workspace's own crates, info from the rest.
const OWN_DEBUG: &str = "info,granular_campaign=debug,granular_physics=debug,granular_queue=debug,granular_report=debug,sqlx=warn";

/// The log filter: RUST_LOG when set (SQL statements still off unless it
/// names sqlx or -vv asks), else from -q/-v.
pub(super) fn log_filter(quiet: bool, verbose: u8, rust_log: Option<&str>) -> String {
    let sqlx = if verbose >= 2 { "" } else { ",sqlx=warn" };
    match rust_log.map(str::trim).filter(|v| !v.is_empty()) {
        Some(env) if env.contains("sqlx") => env.to_string(),
        Some(env) => format!("{env}{sqlx}"),
        None if quiet => "warn".to_string(),
        None => match verbose {
            0 => "info,sqlx=warn".to_string(),
            1 => OWN_DEBUG.to_string(),
            2 => "debug".to_string(),
            _ => "trace".to_string(),
        },
    }
}

pub(super) fn init_logging(quiet: bool, verbose: u8) {
    let rust_log = std::env::var("RUST_LOG").ok();
    let wanted = log_filter(quiet, verbose, rust_log.as_deref());
    let filter = tracing_subscriber::EnvFilter::try_new(&wanted).unwrap_or_else(|e| {
        eprintln!("warning: RUST_LOG='{wanted}' is not a log filter ({e}); using info");
        tracing_subscriber::EnvFilter::new("info,sqlx=warn")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        // A log that cannot be written (stderr on a full disk) must not
        // end the command: tracing's own complaint would go to stderr by
        // eprintln!, which panics there.
        .log_internal_errors(false)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::log_filter;

    #[test]
    fn log_filter_keeps_sql_off_unless_asked() {
        assert_eq!(log_filter(false, 0, None), "info,sqlx=warn");
        assert_eq!(log_filter(true, 0, None), "warn");
        assert_eq!(
            log_filter(false, 1, None),
            "info,granular_campaign=debug,granular_physics=debug,granular_queue=debug,\
             granular_report=debug,sqlx=warn"
        );
        assert_eq!(log_filter(false, 2, None), "debug");
        assert_eq!(log_filter(false, 3, None), "trace");
        assert_eq!(log_filter(false, 0, Some("debug")), "debug,sqlx=warn");
        assert_eq!(log_filter(false, 2, Some("debug")), "debug");
        assert_eq!(
            log_filter(false, 0, Some("debug,sqlx=debug")),
            "debug,sqlx=debug"
        );
        assert_eq!(log_filter(false, 0, Some("  ")), "info,sqlx=warn");
    }
}
