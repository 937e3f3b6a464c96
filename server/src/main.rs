//! `server`: the Cartomatic fusion server (`serve`) and the offline re-fusion of its logs
//! (`replay`).

/// mimalloc: see the dependency's comment in `server/Cargo.toml` (the load benchmark).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::{Context, Result};
use cartomatic_fusion::world::ObjectFilter;
use cartomatic_server::app::{self, ServeOptions};
use cartomatic_server::config::ServerConfig;
use cartomatic_server::replay::{log_paths, replay_files};
use cartomatic_zenoh::ZenohArgs;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Cartomatic fusion server: associates the robots' observations of the same object, fuses
/// their candidate sets, serves the object map over HTTP and Zenoh, logs everything to MCAP.
#[derive(Debug, Parser)]
#[command(name = "server", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log format on stderr: text (coloured only on a terminal) or JSON lines for log
    /// shippers. The level is `RUST_LOG`'s.
    #[arg(long, global = true, value_enum, default_value_t)]
    log_format: cartomatic_zenoh::logging::LogFormat,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the server: replay the log folder, then ingest live observations over Zenoh.
    Serve(ServeArgs),
    /// Re-run the fusion offline over MCAP logs (files or folders) and print the objects.
    Replay(ReplayArgs),
    /// Print the default configuration as TOML (a starting `server.toml`).
    DefaultConfig,
}

#[derive(Debug, clap::Args)]
struct ServeArgs {
    /// Configuration file (TOML; every table optional). Flags below override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// HTTP listen address [default: 127.0.0.1:8080, or [http].bind].
    #[arg(long, value_name = "ADDR")]
    http: Option<String>,
    /// Log folder [default: ./logs, or [log].dir].
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// Model file whose calibration table the fusion uses (repeatable; adds to
    /// [fusion].models).
    #[arg(long, value_name = "FILE")]
    model: Vec<PathBuf>,
    /// Start empty: do not replay the log folder.
    #[arg(long)]
    no_replay: bool,
    /// With no Zenoh configuration file and no --listen/--connect, the server listens on
    /// tcp/127.0.0.1:7447.
    #[command(flatten)]
    zenoh: ZenohArgs,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Format {
    Table,
    Json,
    Csv,
}

#[derive(Debug, clap::Args)]
struct ReplayArgs {
    /// MCAP log files, or folders of them (read in name order).
    #[arg(required = true, value_name = "FILES")]
    files: Vec<PathBuf>,
    /// Configuration file (its [association] and [fusion] tables); flags override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Model calibration to use (repeatable).
    #[arg(long, value_name = "FILE")]
    model: Vec<PathBuf>,
    /// Association gate on the squared Mahalanobis distance.
    #[arg(long)]
    gate_chi2: Option<f64>,
    /// Viewpoint spread as a share of the footprint width.
    #[arg(long)]
    view_factor: Option<f64>,
    /// Largest association distance (m).
    #[arg(long)]
    max_gate_radius: Option<f64>,
    /// Posterior probability at which an object is resolved.
    #[arg(long)]
    resolve_confidence: Option<f64>,
    /// Weight of each observation's evidence (0, 1].
    #[arg(long)]
    evidence_weight: Option<f64>,
    /// Do not merge converging tracks.
    #[arg(long)]
    no_merge: bool,
    /// Output format.
    #[arg(long, value_enum, default_value = "table")]
    format: Format,
}

fn load_config(path: Option<&PathBuf>) -> Result<ServerConfig> {
    match path {
        Some(p) => ServerConfig::load(p).map_err(anyhow::Error::from),
        None => Ok(ServerConfig::default()),
    }
}

/// Sets the calling thread's `nice` level (Linux: `setpriority` on the thread id); warns
/// once if it is refused.
fn set_thread_nice(nice: i32) {
    static WARNED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    if nice == 0 {
        return;
    }
    let tid = rustix::thread::gettid();
    if let Err(e) = rustix::process::setpriority_process(Some(tid), nice)
        && !WARNED.swap(true, std::sync::atomic::Ordering::Relaxed)
    {
        tracing::warn!(
            "[http] thread_nice = {nice} refused ({e}): the HTTP threads keep their priority \
             (a level below 0 needs root or CAP_SYS_NICE)"
        );
    }
}

async fn serve(a: ServeArgs, mut cfg: ServerConfig) -> Result<()> {
    if let Some(h) = a.http {
        cfg.http.bind = h;
    }
    if let Some(d) = a.log_dir {
        cfg.log.dir = d;
    }
    cfg.fusion.models.extend(a.model);
    let mut zargs = a.zenoh;
    if zargs.zenoh_config.is_none() && zargs.listen.is_empty() && zargs.connect.is_empty() {
        zargs.listen.push("tcp/127.0.0.1:7447".to_owned());
    }
    let zenoh = zargs.config().context("zenoh configuration")?;
    let running = app::start(ServeOptions {
        config: cfg,
        zenoh,
        replay: !a.no_replay,
        log: true,
        walls: None,
    })
    .await
    .context("starting the server")?;
    tracing::info!(
        http = %running.http_addr,
        "server ready: HTTP on http://{}  (Ctrl-C to stop)",
        running.http_addr
    );
    app::shutdown_signal().await;
    tracing::info!("stopping");
    let report = running.shutdown().await;
    tracing::info!(
        "stopped: {} observations fused, {} rejected, {} log errors",
        report.fused,
        report.rejected,
        report.log_errors
    );
    Ok(())
}

fn replay(a: ReplayArgs) -> Result<()> {
    let mut cfg = load_config(a.config.as_ref())?;
    if let Some(v) = a.gate_chi2 {
        cfg.association.gate_chi2 = v;
    }
    if let Some(v) = a.view_factor {
        cfg.association.view_factor = v;
    }
    if let Some(v) = a.max_gate_radius {
        cfg.association.max_gate_radius_m = v;
    }
    if let Some(v) = a.resolve_confidence {
        cfg.fusion.resolve_confidence = v;
    }
    if let Some(v) = a.evidence_weight {
        cfg.fusion.evidence_weight = v;
    }
    if a.no_merge {
        cfg.association.merge = false;
    }
    cfg.fusion.models.extend(a.model);
    cfg.validate()?;
    let files = log_paths(&a.files)?;
    let mut world = app::world_of(&cfg)?;
    let bar = indicatif::ProgressBar::new(files.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} files {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let report = replay_files(&mut world, &files, |f, n| {
        bar.set_message(format!("{} ({n} messages)", f.display()));
        bar.inc(1);
    });
    bar.finish_and_clear();
    for u in &report.unreadable {
        eprintln!("skipped {}: {}", u.path.display(), u.error);
    }
    let objects = world.objects(&ObjectFilter::default());
    eprintln!("{} → {} objects", report.summary(), objects.len());
    match a.format {
        Format::Json => {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({ "objects": objects }))?
            );
        }
        Format::Csv => {
            let mut out = String::from("id,class,status,confidence,x,y,z,observations,robots\n");
            for o in &objects {
                cartomatic_proto::csv::line(
                    &mut out,
                    &[
                        o.id.clone(),
                        o.class.clone().unwrap_or_default(),
                        o.status.as_str().to_owned(),
                        format!("{:.4}", o.confidence),
                        format!("{:.3}", o.position[0]),
                        format!("{:.3}", o.position[1]),
                        format!("{:.3}", o.position[2]),
                        o.observations.to_string(),
                        o.robots.join(" "),
                    ],
                );
            }
            print!("{out}");
        }
        Format::Table => {
            println!(
                "{:<11} {:<16} {:<10} {:>6} {:>8} {:>8} {:>6} {:>5}  robots",
                "id", "class", "status", "conf", "x", "y", "z", "obs"
            );
            for o in &objects {
                println!(
                    "{:<11} {:<16} {:<10} {:>6.3} {:>8.3} {:>8.3} {:>6.3} {:>5}  {}",
                    o.id,
                    o.class.as_deref().unwrap_or("-"),
                    o.status.as_str(),
                    o.confidence,
                    o.position[0],
                    o.position[1],
                    o.position[2],
                    o.observations,
                    o.robots.join(",")
                );
            }
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let log_format = cli.log_format;
    cartomatic_zenoh::logging::init(log_format, "info");
    let result = match cli.command {
        // The configuration first: the runtime's threads take `[http] thread_nice` as they
        // start.
        Command::Serve(a) => load_config(a.config.as_ref()).and_then(|cfg| {
            let nice = cfg.http.thread_nice;
            tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .on_thread_start(move || set_thread_nice(nice))
                .build()
                .context("tokio runtime")
                .and_then(|rt| rt.block_on(serve(a, cfg)))
        }),
        Command::Replay(a) => replay(a),
        Command::DefaultConfig => toml::to_string_pretty(&ServerConfig::default())
            .context("serialising the default configuration")
            .map(|t| print!("{t}")),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            cartomatic_zenoh::logging::fatal(log_format, &format_args!("{e:#}"));
            std::process::ExitCode::FAILURE
        }
    }
}
