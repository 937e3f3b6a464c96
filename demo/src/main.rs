//! `cartomatic-demo`: the whole system in one process. The server and N simulated robot agents
//! (each with its own Zenoh session on loopback) explore a seeded arena; it prints progress and
//! the accuracy against the simulator's ground truth. Map page at http://ADDR/.

/// mimalloc, as in the server binary (see `server/Cargo.toml`).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::{Context, Result, bail};
use cartomatic_server::app;
use clap::Parser;
use std::path::PathBuf;

/// Cartomatic demo: the fusion server and N simulated robots in one process, scored against
/// the simulator's ground truth.
#[derive(Debug, Parser)]
#[command(name = "cartomatic-demo", version, about, long_about = None)]
struct DemoArgs {
    /// Log format on stderr: text (coloured only on a terminal) or JSON lines for log
    /// shippers. The level is `RUST_LOG`'s.
    #[arg(long, value_enum, default_value_t)]
    log_format: cartomatic_zenoh::logging::LogFormat,
    /// Simulated robots (r1 … rN), 1 to 64.
    #[arg(long, default_value_t = 7)]
    robots: usize,
    /// Objects in the arena (spread over the ten classes in turn).
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Arena seed (the embedded training database comes from arenas 1 to 3).
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Frames per second of each robot's camera.
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    /// Length of the run (s).
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// HTTP listen address of the server (map page at /).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    http: String,
    /// Write the simulator's ground truth (objects, walls) as JSON here at start.
    #[arg(long, value_name = "FILE")]
    truth_out: Option<PathBuf>,
    /// Write the final fused map (every object, as `GET /objects` gives it) as JSON here.
    #[arg(long, value_name = "FILE")]
    map_out: Option<PathBuf>,
    /// A model from `robot-agent train` [default: split-and-merge RBF trained on the
    /// embedded simulated database, cached in the cache folder].
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// MCAP log folder [default: logs/demo-SEED-UNIXTIME, a fresh one].
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// Where the trained model is cached [default: $XDG_CACHE_HOME/cartomatic or
    /// ~/.cache/cartomatic].
    #[arg(long, value_name = "DIR")]
    cache_dir: Option<PathBuf>,
    /// Zenoh port of the server's listener on 127.0.0.1 [default: a free port].
    #[arg(long)]
    zenoh_port: Option<u16>,
    /// Seconds between progress lines.
    #[arg(long, default_value_t = 5.0)]
    progress: f64,
    /// Agents process frames as fast as they can instead of at --rate (not real time; a
    /// quick look at the outcome, as the end-to-end tests run it).
    #[arg(long)]
    unpaced: bool,
    /// Run on a simulated clock: the agents, the server's look requests (once a simulated
    /// second) and the progress samples in one order, as fast as the machine goes. A run then
    /// repeats exactly, --active ones too; times in the report are simulated seconds.
    #[arg(long)]
    lockstep: bool,
    /// After the run, keep the server (and the map page) up until Ctrl-C.
    #[arg(long)]
    stay: bool,
    /// The harder arena: objects in clusters that touch and a SLAM-like localisation drift
    /// (σ 0.15 m and 3°, slowly varying) instead of 5 cm; use it with --robots 3 --objects 60
    /// (the setting) and --duration 45 (shorter than the default, long enough for three
    /// robots to bring 90 % of the objects into view). The model then learns the hard
    /// arena's views too (its training arenas 1–3, built as hard arenas; about a minute the
    /// first time, then cached).
    #[arg(long)]
    hard: bool,
    /// Do not give the server the arena's floor plan (its walls are then not masked: the
    /// map gets whatever wall and door pieces the agents publish).
    #[arg(long)]
    no_floorplan: bool,
    /// The robots follow the server's look requests: between exploration waypoints they go
    /// and look at the objects still tentative or ambiguous, from the sides not yet seen.
    #[arg(long)]
    active: bool,
    /// Train the model with a `background` class (segments of the training arenas' walls and
    /// furniture): the agents do not publish what it scores best, so wall pieces stay out of
    /// the map without a floor plan.
    #[arg(long)]
    background: bool,
    /// With --hard and the floor plan, the agents do not correct their drifting poses against
    /// its walls (the server's relative drift filter then does what it can).
    #[arg(long)]
    no_relocalise: bool,
    /// Print the final report as JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Write an SVG plot of the fused and single-view accuracy over the run here.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
}

async fn demo(a: DemoArgs) -> Result<()> {
    use cartomatic_demo::demo::{self, DemoOptions};
    let log_dir = a.log_dir.unwrap_or_else(|| {
        let t = cartomatic_zenoh::now_ns() / 1_000_000_000;
        PathBuf::from(format!("logs/demo-{}-{t}", a.seed))
    });
    if !(a.progress.is_finite() && a.progress > 0.0) {
        bail!("--progress must be a positive number of seconds");
    }
    let opts = DemoOptions {
        robots: a.robots,
        objects: a.objects,
        seed: a.seed,
        rate_hz: a.rate,
        duration_s: a.duration,
        http: a.http,
        truth_out: a.truth_out,
        map_out: a.map_out,
        model: a.model,
        log_dir,
        cache_dir: a.cache_dir.unwrap_or_else(demo::default_cache_dir),
        zenoh_port: a.zenoh_port.unwrap_or(0),
        unpaced: a.unpaced,
        lockstep: a.lockstep,
        hard: a.hard,
        floorplan: !a.no_floorplan,
        active: a.active,
        background: a.background,
        relocalise: !a.no_relocalise,
        progress_every: Some(std::time::Duration::from_secs_f64(a.progress)),
    };
    eprintln!(
        "demo: {} robots at {} Hz for {} s in arena {} ({} objects); preparing the model…",
        opts.robots, opts.rate_hz, opts.duration_s, opts.seed, opts.objects
    );
    let d = demo::start(opts).await.context("starting the demo")?;
    eprintln!(
        "demo: running — live map at http://{}/  (log {})",
        d.server.http_addr,
        d.server
            .shared
            .log_path
            .lock()
            .ok()
            .and_then(|p| p.clone())
            .unwrap_or_default()
            .display()
    );
    let (report, server) = d
        .run_to_end(std::time::Duration::from_secs(10))
        .await
        .context("running the demo")?;
    if let Some(path) = &a.plot {
        let title = format!(
            "{} robots, {} objects, arena {}",
            report.robots, report.score.truth, report.seed
        );
        let svg = demo::plot_svg(&report.series, report.score.truth, &title)?;
        std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("demo: plot written to {}", path.display());
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("\ndemo finished:\n{}", demo::summary_table(&report));
    }
    if a.stay {
        eprintln!(
            "demo: the map stays up at http://{}/ (Ctrl-C to stop)",
            server.http_addr
        );
        app::shutdown_signal().await;
    }
    server.shutdown().await;
    Ok(())
}

fn main() -> std::process::ExitCode {
    let args = DemoArgs::parse();
    cartomatic_zenoh::logging::init(args.log_format, "info");
    let result = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("tokio runtime")
        .and_then(|rt| rt.block_on(demo(args)));
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
