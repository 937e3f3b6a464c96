//! `cartomatic-replay`: a demo run's MCAP log replayed through this build's fusion, with the
//! run's own server configuration (the arena's floor plan, the model's calibration, what the
//! run's options change) and any settings changed by `--set`, and the fused map scored against
//! the arena's truth as the demo scores it.
//!
//! The robots' observations are the run's: a change to association or fusion is measured on
//! the very views that showed a problem, in a fraction of a second per run, where a new demo
//! run would see other views (real time) or take a minute (`--lockstep`). Active runs are
//! replayed without their feedback: the robots went where the recorded run's server sent them.
//!
//!     cargo run --release -p cartomatic-demo -- --hard --robots 3 --objects 60 --duration 45 \
//!         --background --active --lockstep --seed 25 --log-dir logs/hard-25
//!     cargo run --release -p cartomatic-demo --bin cartomatic-replay -- --hard --robots 3 \
//!         --objects 60 --background --seed 25 --set association.span_merge=0 logs/hard-25

use anyhow::{Context, Result, bail};
use cartomatic_demo::demo::{self, DemoOptions, Training};
use cartomatic_server::config::ServerConfig;
use clap::Parser;
use std::path::PathBuf;

/// Replays a demo run's log through the fusion and scores the map against the truth.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// The run's MCAP log files, or folders of them (read in name order).
    #[arg(required = true, value_name = "LOGS")]
    logs: Vec<PathBuf>,
    /// The run's arena seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// The run's robots (the arena depends on them).
    #[arg(long, default_value_t = 7)]
    robots: usize,
    /// The run's objects.
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// The run was `--hard`.
    #[arg(long)]
    hard: bool,
    /// The run was `--background` (its model has the background class).
    #[arg(long)]
    background: bool,
    /// The run was `--no-floorplan`.
    #[arg(long)]
    no_floorplan: bool,
    /// The run was `--no-relocalise`.
    #[arg(long)]
    no_relocalise: bool,
    /// The run's model file (by default the demo's, from the cache, as the run had it).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Model cache folder [default: $XDG_CACHE_HOME/cartomatic or ~/.cache/cartomatic].
    #[arg(long, value_name = "DIR")]
    cache_dir: Option<PathBuf>,
    /// Change one server setting, as `table.key=value` (`server.toml`'s names, the value in
    /// JSON: `association.span_merge=0`, `fusion.resolve_confidence=0.9`). Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the fused map (as `GET /objects` gives it) here.
    #[arg(long, value_name = "FILE")]
    map_out: Option<PathBuf>,
    /// Print the score as JSON instead of a line.
    #[arg(long)]
    json: bool,
}

/// `cfg` with `key=value` set (`key` a dotted path into `server.toml`).
fn set(cfg: &ServerConfig, assignment: &str) -> Result<ServerConfig> {
    let Some((key, value)) = assignment.split_once('=') else {
        bail!("--set {assignment}: expected table.key=value");
    };
    let mut tree = serde_json::to_value(cfg).context("the configuration as JSON")?;
    let mut node = &mut tree;
    for part in key.split('.') {
        node = node
            .get_mut(part)
            .with_context(|| format!("--set {assignment}: no setting {key}"))?;
    }
    *node =
        serde_json::from_str(value).unwrap_or_else(|_| serde_json::Value::String(value.to_owned()));
    serde_json::from_value(tree).with_context(|| format!("--set {assignment}"))
}

fn main() -> Result<()> {
    let a = Args::parse();
    // The settings and the logs are checked before the model is loaded (or trained, on first
    // use).
    for s in &a.set {
        set(&ServerConfig::default(), s)?;
    }
    let files = cartomatic_server::replay::log_paths(&a.logs)?;
    let opts = DemoOptions {
        robots: a.robots,
        objects: a.objects,
        seed: a.seed,
        hard: a.hard,
        background: a.background,
        floorplan: !a.no_floorplan,
        relocalise: !a.no_relocalise,
        ..DemoOptions::default()
    };
    let cache = a.cache_dir.unwrap_or_else(demo::default_cache_dir);
    let training = Training {
        background: a.background,
        hard: a.hard,
    };
    let (_, model_file) =
        demo::demo_model_with(a.model.as_deref(), &cache, training).context("the model")?;
    let sim = demo::simulation_of(&opts);
    let mut cfg = demo::run_config(&opts, &sim, &model_file);
    for s in &a.set {
        cfg = set(&cfg, s)?;
    }
    cfg.validate().context("the configuration")?;
    let mut world = cartomatic_server::app::world_of(&cfg).context("the fusion")?;
    if opts.floorplan {
        world.set_walls(sim.arena.floor_plan());
    }
    let report = cartomatic_server::replay::replay_files(&mut world, &files, |_, _| {});
    for u in &report.unreadable {
        eprintln!("skipped {}: {}", u.path.display(), u.error);
    }
    eprintln!("{}", report.summary());
    let objects = world.objects(&Default::default());
    if let Some(path) = &a.map_out {
        let json = serde_json::to_vec_pretty(&objects)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    let score = demo::score(&objects, &demo::truth_of(&sim), 3);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&score)?);
    } else {
        println!(
            "seed {}: {} observations; right {} of {} ({:.1} %), duplicates {}, false objects {}, \
             found {} of {}, median error {:.3} m",
            a.seed,
            report.observations,
            score.correct,
            score.eligible,
            100.0 * score.accuracy(),
            score.duplicates,
            score.false_objects,
            score.truth_found,
            score.truth,
            score.median_position_error_m
        );
    }
    Ok(())
}
