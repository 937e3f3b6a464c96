//! `cartomatic-demo`: the whole system in one process (issue #7).
//!
//! A seeded simulated arena ([`cartomatic_sim`]), one robot agent per simulated robot, each
//! on its own thread with **its own Zenoh session** connected to the server's listener on
//! loopback and running [`robot_agent::node::run_agent`] (the code of `robot-agent run`), and
//! the server started by [`cartomatic_server::app::start`] (the code of `server serve`). Nothing is
//! short-circuited: every observation crosses Zenoh, validation, association, fusion and the
//! MCAP log, and the map page at `/` shows it live.
//!
//! The scoring here is also what the end-to-end tests assert ([`score`], [`SingleView`]):
//! - an object *seen at least `min_views` times* is correct when it is `resolved` with the
//!   class of the nearest true object (floor-plane distance);
//! - a *duplicate* is a confirmed object (not tentative) whose nearest true object, within
//!   [`MATCH_RADIUS_M`], is already the nearest of another confirmed object;
//! - a *false object* is a confirmed object with no true object within [`MATCH_RADIUS_M`];
//! - the *single-view accuracy* is the share of published observations whose best candidate
//!   (the first of the set, which is sorted by score) is the class of the nearest true object:
//!   the most favourable reading of one view, so that the fused accuracy is compared with the
//!   classifier at its best.

use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::{Dataset, FeatureSets};
use cartomatic_fusion::floorplan::Wall;
use cartomatic_fusion::world::ObjectFilter;
use cartomatic_perception::relocalise::RelocaliseConfig;
use cartomatic_proto::{FusedObject, ObjectStatus, Observation, THESIS_CLASSES, keys};
use cartomatic_server::app::{self, Running, ServeOptions, StartError};
use cartomatic_server::config::ServerConfig;
use cartomatic_sim::robots::RobotConfig;
use cartomatic_sim::{DRIFT_SIGMA_PER_AMPLITUDE, SimConfig, Simulation};
use cartomatic_zenoh::ZenohArgs;
use robot_agent::lockstep::Lockstep;
use robot_agent::node::{AgentConfig, AgentStats, Source, run_agent};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A fused object farther than this from every true object is a false object (m).
pub const MATCH_RADIUS_M: f64 = 0.5;
/// An observation this close to a true object (floor plane) is of a real object (issue #19,
/// item 4: the share of an agent's observations that are).
pub const ON_OBJECT_M: f64 = 0.3;

/// The simulated training database checked in under `data/sim-db` (seed 1: arenas 1–3),
/// embedded so that the demo trains its model on a fresh clone from anywhere.
const SIM_DB_TRAIN: &str = include_str!("../../data/sim-db/train.csv");

/// The demo's classifier: split-and-merge RBF networks, `k = 5.5` (the README's model).
const DEMO_CLASSIFIER: (&str, &str) = ("rbf-split-merge", "k=5.5");

/// Everything that can stop the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The model could not be loaded or trained.
    #[error("model: {0}")]
    Model(String),
    /// The server did not start.
    #[error(transparent)]
    Start(#[from] StartError),
    /// A Zenoh session or declaration failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A file could not be written.
    #[error("{0}")]
    Io(String),
    /// A parameter is out of range.
    #[error("{0}")]
    Invalid(String),
}

/// The demo's parameters (`cartomatic-demo --help`).
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Simulated robots (`r1` …).
    pub robots: usize,
    /// Objects in the arena.
    pub objects: usize,
    /// Arena seed (the training database uses arenas 1–3).
    pub seed: u64,
    /// Frames per second of each robot.
    pub rate_hz: f64,
    /// Length of the run (s of simulated time; wall time too unless `unpaced`).
    pub duration_s: f64,
    /// HTTP bind address.
    pub http: String,
    /// Write the ground truth JSON here at start.
    pub truth_out: Option<PathBuf>,
    /// Write the final fused map (every object, as `GET /objects` gives it) as JSON here.
    pub map_out: Option<PathBuf>,
    /// A model file; none trains one on the embedded database (cached in `cache_dir`).
    pub model: Option<PathBuf>,
    /// MCAP log folder (a fresh one per run by default).
    pub log_dir: PathBuf,
    /// Where the trained model is cached.
    pub cache_dir: PathBuf,
    /// Zenoh port of the server's listener on 127.0.0.1 (0: a free one).
    pub zenoh_port: u16,
    /// Agents process frames as fast as they can (tests): the run is not real time.
    pub unpaced: bool,
    /// Run on a simulated clock ([`robot_agent::lockstep`]): the agents, the server's look
    /// requests and the score sampled each simulated second, as fast as the machine goes, in
    /// the same order in every run. An active run then repeats exactly, as a passive one does
    /// in real time. Implies `unpaced`.
    pub lockstep: bool,
    /// The harder arena ([`SimConfig::hard`]: objects in touching clusters, SLAM-like drift),
    /// and a model that learnt its views too ([`Training::hard`]).
    pub hard: bool,
    /// Give the server the arena's floor plan, whose walls it masks (the default); without
    /// it, wall and door pieces the agents publish reach the map unless they reject them.
    pub floorplan: bool,
    /// The agents follow the server's look requests (issue #19, item 3): they go and look
    /// at the objects it is unsure of, between their exploration waypoints.
    pub active: bool,
    /// Train the demo's model with a `background` class ([`demo_model_with`]): the agents
    /// then publish only what is not background.
    pub background: bool,
    /// With a floor plan and a drifting localisation (`hard`), the agents correct their poses
    /// against the walls ([`relocalise_of`]) and the server's relative drift filter stays off.
    pub relocalise: bool,
    /// Print a progress line this often (none: quiet).
    pub progress_every: Option<Duration>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            robots: 7,
            objects: 30,
            seed: 7,
            rate_hz: 5.0,
            duration_s: 60.0,
            http: "127.0.0.1:8080".into(),
            truth_out: None,
            map_out: None,
            model: None,
            log_dir: PathBuf::from("logs/demo"),
            cache_dir: default_cache_dir(),
            zenoh_port: 0,
            unpaced: false,
            lockstep: false,
            hard: false,
            floorplan: true,
            active: false,
            background: false,
            relocalise: true,
            progress_every: Some(Duration::from_secs(5)),
        }
    }
}

/// `$XDG_CACHE_HOME/cartomatic`, else `~/.cache/cartomatic`, else `./.cartomatic-cache`.
pub fn default_cache_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(x).join("cartomatic");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(h).join(".cache").join("cartomatic");
    }
    PathBuf::from(".cartomatic-cache")
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The model of the demo: `path` if given, else the cached one trained on the embedded
/// simulated database (trained and cached on first use). Returns it and its file.
pub fn demo_model(path: Option<&Path>, cache_dir: &Path) -> Result<(Model, PathBuf), DemoError> {
    demo_model_with(path, cache_dir, Training::default())
}

/// What the demo's model is trained on besides the embedded database ([`demo_model_with`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Training {
    /// An 11th class, `background`, of what the training arenas' walls and furniture give the
    /// pipeline.
    pub background: bool,
    /// The views of the hard arena's training arenas too ([`hard_training_rows`]).
    pub hard: bool,
}

/// The hard arena's training arenas ([`hard_training_rows`]): seeds 1 to 3 of
/// [`SimConfig::hard`], as the embedded database's are of the default arena.
pub const HARD_TRAINING_ARENAS: usize = 3;

/// Training rows, in the embedded database's CSV columns, of the views of `config`'s arenas
/// built as hard arenas ([`SimConfig::hard`], with its perception): objects in touching
/// clusters, seen partly hidden by their neighbours, and the segments the touching-object
/// perception makes of them. The embedded database's arenas keep objects 0.3 m apart, so a
/// model trained on it alone has seen few of the partial views a cluster gives; a black chair
/// behind a box, seen as its backrest and two legs, then looks more like a wheeled chair than
/// like any black chair it learnt. Only the training share of each class
/// ([`cartomatic_sim::dataset::DatasetConfig::train_fraction`]) is kept, as in the embedded
/// database; segments below its purity (two objects joined) are left out.
pub fn hard_training_rows(config: &cartomatic_sim::dataset::DatasetConfig) -> String {
    let (samples, _) = cartomatic_sim::dataset::build(config, &SimConfig::hard(1), |_, _| {});
    let mut text = String::new();
    for sample in samples.iter().filter(|s| s.train) {
        push_training_row(&mut text, THESIS_CLASSES[sample.class], &sample.features);
    }
    text
}

/// Appends one row in the embedded database's columns: the label, the 12 features, and zeros
/// in the bookkeeping columns the classifiers ignore.
fn push_training_row(text: &mut String, label: &str, features: &[f64]) {
    let columns = SIM_DB_TRAIN
        .lines()
        .next()
        .map_or(0, |h| h.split(',').count());
    let mut row = vec![label.to_owned()];
    row.extend(features.iter().map(|v| format!("{v:.6}")));
    row.resize(columns, "0".to_owned());
    text.push_str(&row.join(","));
    text.push('\n');
}

/// Background segments in the demo's training set when asked for ([`demo_model_with`]):
/// views per training arena, and the most samples kept (evenly spread over those found, about
/// twice a class's share of the object database).
const BACKGROUND_VIEWS: usize = 120;
const BACKGROUND_SAMPLES: usize = 150;

/// [`demo_model`], trained on more than the embedded database:
/// - with `training.background`, an 11th class, `background`, trained on what the walls and
///   furniture of the training arenas give the pipeline
///   ([`cartomatic_sim::dataset::background`]); the agents drop what it scores best (issue
///   #19, item 4: no floor plan needed to keep wall pieces out of the map);
/// - with `training.hard`, the views of the hard arena's training arenas
///   ([`hard_training_rows`]; about a minute on first use, then cached).
pub fn demo_model_with(
    path: Option<&Path>,
    cache_dir: &Path,
    training: Training,
) -> Result<(Model, PathBuf), DemoError> {
    let Training { background, hard } = training;
    if let Some(p) = path {
        let m = Model::load(p).map_err(|e| DemoError::Model(format!("{}: {e}", p.display())))?;
        return Ok((m, p.to_owned()));
    }
    let (name, param) = DEMO_CLASSIFIER;
    let key = fnv1a(
        format!(
            "{SIM_DB_TRAIN}\n{name} {param}{}{}",
            if background {
                format!(" background {BACKGROUND_VIEWS} {BACKGROUND_SAMPLES}")
            } else {
                String::new()
            },
            if hard {
                // The arena and perception parameters the views are made with: a change to
                // either trains the model again.
                let sim = SimConfig::hard(1);
                let perception = serde_json::to_string(&sim.perception()).unwrap_or_default();
                let sim = serde_json::to_string(&sim).unwrap_or_default();
                format!(" hard {HARD_TRAINING_ARENAS} {sim} {perception}")
            } else {
                String::new()
            }
        )
        .as_bytes(),
    );
    let file = cache_dir.join(format!("demo-model-{key:016x}.json"));
    if let Ok(m) = Model::load(&file) {
        return Ok((m, file));
    }
    let mut text = SIM_DB_TRAIN.to_owned();
    if hard {
        tracing::info!("training the demo's model on the hard arena's views too (once, cached)");
        let config = cartomatic_sim::dataset::DatasetConfig {
            arenas: HARD_TRAINING_ARENAS,
            ..Default::default()
        };
        text.push_str(&hard_training_rows(&config));
    }
    if background {
        let found = cartomatic_sim::dataset::background(
            &cartomatic_sim::dataset::DatasetConfig::default(),
            &SimConfig::default(),
            BACKGROUND_VIEWS,
            AgentConfig::new("r1").min_points,
        );
        let step = (found.len() as f64 / BACKGROUND_SAMPLES as f64).max(1.0);
        for k in 0..BACKGROUND_SAMPLES.min(found.len()) {
            let f = &found[(k as f64 * step) as usize];
            push_training_row(&mut text, cartomatic_sim::dataset::BACKGROUND, f);
        }
    }
    let data = Dataset::parse_csv(&text, Path::new("data/sim-db/train.csv"))
        .map_err(|e| DemoError::Model(e.to_string()))?;
    let spec = ClassifierSpec::parse(name, &[param.to_owned()])
        .map_err(|e| DemoError::Model(e.to_string()))?;
    let model = Model::train(
        &data,
        &spec,
        &FeatureSets::default_for(data.dim),
        5,
        1,
        |_, _| {},
    )
    .map_err(|e| DemoError::Model(e.to_string()))?;
    std::fs::create_dir_all(cache_dir)
        .map_err(|e| DemoError::Io(format!("{}: {e}", cache_dir.display())))?;
    model
        .save(&file)
        .map_err(|e| DemoError::Model(format!("{}: {e}", file.display())))?;
    Ok((model, file))
}

/// One true object of the arena.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TruthObject {
    /// The simulator's object id.
    pub id: u32,
    /// Class index in [`THESIS_CLASSES`].
    pub class: usize,
    /// Footprint centre (m, `map`).
    pub xy: [f64; 2],
}

/// The true objects of a simulation.
pub fn truth_of(sim: &Simulation) -> Vec<TruthObject> {
    sim.arena
        .objects
        .iter()
        .map(|o| TruthObject {
            id: o.id,
            class: o.class,
            xy: [f64::from(o.xy[0]), f64::from(o.xy[1])],
        })
        .collect()
}

/// The agents' correction of a drifting localisation against the arena's walls
/// ([`cartomatic_perception::relocalise`]), with the simulator's drift as its prior; `None`
/// for a LIDAR's localisation (the default arena's few centimetres).
pub fn relocalise_of(sim: &Simulation) -> Option<(RelocaliseConfig, Vec<Wall>)> {
    let robot = &sim.config.robot;
    if robot.position_drift_m <= RobotConfig::default().position_drift_m {
        return None;
    }
    let config = RelocaliseConfig {
        position_sigma_m: f64::from(robot.position_drift_m * DRIFT_SIGMA_PER_AMPLITUDE),
        heading_sigma_deg: f64::from(robot.heading_drift_rad * DRIFT_SIGMA_PER_AMPLITUDE)
            .to_degrees(),
        ..RelocaliseConfig::default()
    };
    Some((config, sim.arena.floor_plan()))
}

/// [`relocalise_of`] for a run of `opts`: only with the floor plan and `relocalise`.
pub fn run_relocalise(
    opts: &DemoOptions,
    sim: &Simulation,
) -> Option<(RelocaliseConfig, Vec<Wall>)> {
    (opts.floorplan && opts.relocalise)
        .then(|| relocalise_of(sim))
        .flatten()
}

/// The nearest true object to `xy` and its distance.
pub fn nearest(truth: &[TruthObject], xy: [f64; 2]) -> Option<(usize, f64)> {
    truth
        .iter()
        .enumerate()
        .map(|(i, t)| (i, (t.xy[0] - xy[0]).hypot(t.xy[1] - xy[1])))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// How a fused map compares with the truth (see the module documentation).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Score {
    /// Objects in the map.
    pub objects: usize,
    /// Confirmed objects (ambiguous or resolved).
    pub confirmed: usize,
    /// Objects seen at least `min_views` times.
    pub eligible: usize,
    /// Of those, resolved with the true class.
    pub correct: usize,
    /// Of those, resolved with another class.
    pub wrong: usize,
    /// Of those, not resolved yet.
    pub unresolved: usize,
    /// Of those, farther than 0.25 m from their true object.
    pub far: usize,
    /// Largest floor-plane error of those (m).
    pub max_position_error_m: f64,
    /// Mean floor-plane error of those (m).
    pub mean_position_error_m: f64,
    /// Median floor-plane error of those (m).
    pub median_position_error_m: f64,
    /// Confirmed objects on a true object another confirmed object already claims.
    pub duplicates: usize,
    /// Confirmed objects with no true object within [`MATCH_RADIUS_M`].
    pub false_objects: usize,
    /// True objects some confirmed object matches.
    pub truth_found: usize,
    /// True objects some object within [`MATCH_RADIUS_M`] resolves with their class (seen
    /// any number of times; a duplicate does not count twice).
    pub truth_right: usize,
    /// True objects in the arena.
    pub truth: usize,
}

impl Score {
    /// `correct / eligible` (0 when nothing is eligible).
    pub fn accuracy(&self) -> f64 {
        if self.eligible == 0 {
            0.0
        } else {
            self.correct as f64 / self.eligible as f64
        }
    }
}

/// Scores `objects` against `truth`, counting objects seen at least `min_views` times.
pub fn score(objects: &[FusedObject], truth: &[TruthObject], min_views: u64) -> Score {
    let mut s = Score {
        objects: objects.len(),
        truth: truth.len(),
        ..Score::default()
    };
    let mut claimed = vec![false; truth.len()];
    let mut right = vec![false; truth.len()];
    let mut err_sum = 0.0;
    let mut errors = Vec::new();
    for o in objects {
        let Some((i, d)) = nearest(truth, [o.position[0], o.position[1]]) else {
            continue;
        };
        if o.status == ObjectStatus::Resolved
            && d <= MATCH_RADIUS_M
            && o.class.as_deref() == Some(THESIS_CLASSES[truth[i].class])
        {
            right[i] = true;
        }
        if o.status != ObjectStatus::Tentative {
            s.confirmed += 1;
            if d > MATCH_RADIUS_M {
                s.false_objects += 1;
            } else if claimed[i] {
                s.duplicates += 1;
            } else {
                claimed[i] = true;
            }
        }
        if o.observations >= min_views {
            s.eligible += 1;
            err_sum += d;
            errors.push(d);
            s.max_position_error_m = s.max_position_error_m.max(d);
            if d > 0.25 {
                s.far += 1;
            }
            match (&o.class, o.status) {
                (Some(c), ObjectStatus::Resolved) if c == THESIS_CLASSES[truth[i].class] => {
                    s.correct += 1
                }
                (_, ObjectStatus::Resolved) => s.wrong += 1,
                _ => s.unresolved += 1,
            }
        }
    }
    s.truth_found = claimed.iter().filter(|&&c| c).count();
    s.truth_right = right.iter().filter(|&&c| c).count();
    if s.eligible > 0 {
        s.mean_position_error_m = err_sum / s.eligible as f64;
        errors.sort_by(f64::total_cmp);
        let n = errors.len();
        s.median_position_error_m = if n % 2 == 1 {
            errors[n / 2]
        } else {
            (errors[n / 2 - 1] + errors[n / 2]) / 2.0
        };
    }
    s
}

/// Single-view accuracy of the published observations (see the module documentation).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SingleView {
    /// Observations seen.
    pub observations: u64,
    /// Whose best candidate is the nearest true object's class.
    pub correct: u64,
    /// With no true object within [`MATCH_RADIUS_M`] (not scored).
    pub unmatched: u64,
    /// Within [`ON_OBJECT_M`] of a true object: real objects, not wall or door pieces
    /// (issue #19, item 4).
    pub on_objects: u64,
}

impl SingleView {
    /// Scores one observation.
    pub fn add(&mut self, obs: &Observation, truth: &[TruthObject]) {
        self.observations += 1;
        let near = nearest(truth, [obs.position[0], obs.position[1]]);
        if near.is_some_and(|(_, d)| d <= ON_OBJECT_M) {
            self.on_objects += 1;
        }
        match near {
            Some((i, d)) if d <= MATCH_RADIUS_M => {
                if obs
                    .candidates
                    .first()
                    .is_some_and(|c| c.class == THESIS_CLASSES[truth[i].class])
                {
                    self.correct += 1;
                }
            }
            _ => self.unmatched += 1,
        }
    }

    /// The share of the observations within [`ON_OBJECT_M`] of a true object (1 with none).
    pub fn on_object_share(&self) -> f64 {
        if self.observations == 0 {
            1.0
        } else {
            self.on_objects as f64 / self.observations as f64
        }
    }

    /// `correct / matched` (0 with none).
    pub fn accuracy(&self) -> f64 {
        let matched = self.observations - self.unmatched;
        if matched == 0 {
            0.0
        } else {
            self.correct as f64 / matched as f64
        }
    }
}

/// The run's state at one instant (sampled every second): what the report's `series` and the
/// `--plot` SVG hold (issue #19: time to a right map).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Progress {
    /// Seconds since the agents started.
    pub t_s: f64,
    /// True objects some confirmed object matches.
    pub found: usize,
    /// Objects resolved (any class).
    pub resolved: usize,
    /// True objects resolved with their class ([`Score::truth_right`]).
    pub right: usize,
    /// Objects seen at least 3 times.
    pub eligible: usize,
    /// Fused accuracy on those (resolved right among them / `eligible`).
    pub fused_accuracy: f64,
    /// Single-view accuracy of the observations published so far.
    pub single_view_accuracy: f64,
    /// Observations scored for it (those near a true object).
    pub single_view_observations: u64,
}

impl Progress {
    /// The state of `objects` against `truth` at `t_s`, with the single-view accuracy so far.
    pub fn of(
        t_s: f64,
        objects: &[FusedObject],
        truth: &[TruthObject],
        single_view: &SingleView,
    ) -> Self {
        let any = score(objects, truth, 1);
        let seen3 = score(objects, truth, 3);
        Self {
            t_s,
            found: any.truth_found,
            resolved: any.correct + any.wrong,
            right: any.truth_right,
            eligible: seen3.eligible,
            fused_accuracy: seen3.accuracy(),
            single_view_accuracy: single_view.accuracy(),
            single_view_observations: single_view.observations - single_view.unmatched,
        }
    }
}

/// The SVG plot of a run (plotters): fused accuracy (objects seen 3 times or more) and
/// single-view accuracy against time, and the share of the true objects resolved with their
/// right class.
pub fn plot_svg(series: &[Progress], truth: usize, title: &str) -> Result<String, DemoError> {
    // Each curve from its first defined point (an accuracy of nothing is not 0).
    let curve = |value: &dyn Fn(&Progress) -> Option<f64>| -> Vec<(f64, f64)> {
        series
            .iter()
            .filter_map(|p| value(p).map(|v| (p.t_s, v)))
            .collect()
    };
    plot_curves_svg(
        &[
            (
                "fused accuracy (objects seen ≥ 3 times)",
                curve(&|p| (p.eligible > 0).then_some(100.0 * p.fused_accuracy)),
            ),
            (
                "single-view accuracy",
                curve(&|p| {
                    (p.single_view_observations > 0).then_some(100.0 * p.single_view_accuracy)
                }),
            ),
            (
                "true objects resolved right",
                curve(&|p| Some(100.0 * p.right as f64 / truth.max(1) as f64)),
            ),
        ],
        title,
    )
}

/// An SVG plot (plotters) of named curves `(t s, %)` on one time axis: the active against
/// passive comparison (`cartomatic-active`).
pub fn plot_curves_svg(
    curves: &[(&str, Vec<(f64, f64)>)],
    title: &str,
) -> Result<String, DemoError> {
    use plotters::prelude::*;
    let plot_err = |e: &dyn std::fmt::Display| DemoError::Io(format!("plot: {e}"));
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
    ];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&e))?;
        let t_max = curves
            .iter()
            .flat_map(|c| c.1.iter().map(|p| p.0))
            .fold(1.0f64, f64::max);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_max, 0.0..100.0)
            .map_err(|e| plot_err(&e))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("%")
            .draw()
            .map_err(|e| plot_err(&e))?;
        for (k, (label, points)) in curves.iter().enumerate() {
            let colour = colours[k % colours.len()];
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    colour.stroke_width(2),
                ))
                .map_err(|e| plot_err(&e))?
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(&e))?;
        root.present().map_err(|e| plot_err(&e))?;
    }
    Ok(svg)
}

/// The simulation of the demo's parameters.
pub fn simulation(seed: u64, robots: usize, objects: usize) -> Simulation {
    let mut cfg = SimConfig {
        robots,
        ..SimConfig::default()
    };
    cfg.arena.objects = objects;
    Simulation::new(seed, &cfg)
}

/// The simulation of a run's options: [`simulation`], or with `hard` the harder arena of
/// [`SimConfig::hard`] (its clusters and drift) with the given robots and objects.
pub fn simulation_of(opts: &DemoOptions) -> Simulation {
    if opts.hard {
        let mut cfg = SimConfig::hard(opts.robots);
        cfg.arena.objects = opts.objects;
        Simulation::new(opts.seed, &cfg)
    } else {
        simulation(opts.seed, opts.robots, opts.objects)
    }
}

/// The server configuration of a demo on `sim`: the arena's bounds, the log folder, the
/// HTTP address and the model's calibration.
pub fn server_config(sim: &Simulation, http: &str, log_dir: &Path, model: &Path) -> ServerConfig {
    let mut cfg = ServerConfig::default();
    let a = &sim.arena.config;
    cfg.arena.min = [0.0, 0.0, -0.5];
    cfg.arena.max = [f64::from(a.width_m), f64::from(a.depth_m), 3.0];
    cfg.http.bind = http.to_owned();
    cfg.log.dir = log_dir.to_owned();
    cfg.fusion.models = vec![model.to_owned()];
    // A drifting localisation (the hard arena's SLAM): the server estimates each robot's drift
    // from the others' views, with the simulator's own σ as its prior (the heading's stays the
    // default's: see `DriftConfig::heading_sigma_deg`).
    let robot = &sim.config.robot;
    if robot.position_drift_m > RobotConfig::default().position_drift_m {
        let d = &mut cfg.association.drift;
        d.enabled = true;
        d.position_sigma_m = f64::from(robot.position_drift_m * DRIFT_SIGMA_PER_AMPLITUDE);
    }
    cfg
}

/// The server configuration of a run of `opts` on `sim` ([`server_config`], and what the
/// run's options change in it); `cartomatic-replay` replays a run's log with it.
pub fn run_config(opts: &DemoOptions, sim: &Simulation, model_file: &Path) -> ServerConfig {
    let mut config = server_config(sim, &opts.http, &opts.log_dir, model_file);
    if run_relocalise(opts, sim).is_some() {
        // The agents put their poses right against the walls, in absolute terms; the server's
        // relative filter, with the raw drift's σ as its prior, would move the corrected views
        // by more than what is left of their drift (hard arena, seeds 23–27 on the simulated
        // clock: median position error 0.08–0.15 m with it, 0.08–0.09 m without).
        config.association.drift.enabled = false;
    }
    if opts.lockstep {
        // The look requests go out when the conductor says, once a simulated second.
        config.look.period_s = 0.0;
    }
    config
}

/// A Zenoh configuration: peer mode, multicast scouting off, these endpoints.
pub fn zenoh_config(
    listen: &[String],
    connect: &[String],
    mode: Option<&str>,
) -> Result<zenoh::Config, DemoError> {
    ZenohArgs {
        listen: listen.to_vec(),
        connect: connect.to_vec(),
        mode: mode.map(str::to_owned),
        ..ZenohArgs::default()
    }
    .config()
    .map_err(|e| DemoError::Zenoh(e.to_string()))
}

/// A free TCP port on 127.0.0.1 (bound, then released).
pub fn free_port() -> Result<u16, DemoError> {
    cartomatic_zenoh::loopback::free_port().map_err(|e| DemoError::Io(format!("no free port: {e}")))
}

/// A running simulated agent.
#[derive(Debug)]
pub struct AgentHandle {
    /// Its robot id.
    pub robot_id: String,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Result<AgentStats, String>>,
}

impl AgentHandle {
    /// Asks it to stop after the current frame.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Waits for it; its counters.
    pub fn join(self) -> Result<AgentStats, String> {
        self.thread
            .join()
            .unwrap_or_else(|_| Err(format!("agent {} panicked", self.robot_id)))
    }

    /// True once its run has ended.
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }
}

/// Starts the agent of robot `robot` of `sim` on its own thread and its own Zenoh session
/// (`zenoh`), for `frames` frames at `rate_hz` (`unpaced`: as fast as it can), its first
/// frame `phase` after its session is open (robots of a real fleet are not in step: the demo
/// spreads their frames over the period instead of rendering all of them at once). After its
/// last frame the session stays open `linger` more (a robot that has finished exploring is
/// still on the network, its publication cache still answering late subscribers).
pub fn spawn_agent(
    sim: &Simulation,
    robot: usize,
    model: &Model,
    zenoh: zenoh::Config,
    rate_hz: f64,
    frames: u64,
    unpaced: bool,
    phase: Duration,
    linger: Duration,
) -> Result<AgentHandle, DemoError> {
    let mut cfg = AgentConfig::new(&Simulation::robot_id(robot));
    cfg.rate_hz = rate_hz;
    cfg.max_frames = Some(frames);
    cfg.unpaced = unpaced;
    spawn_agent_with(sim, robot, model, zenoh, cfg, phase, linger)
}

/// [`spawn_agent`] with an agent configuration of its own (`cfg.robot_id` is robot `robot`'s
/// id).
pub fn spawn_agent_with(
    sim: &Simulation,
    robot: usize,
    model: &Model,
    zenoh: zenoh::Config,
    cfg: AgentConfig,
    phase: Duration,
    linger: Duration,
) -> Result<AgentHandle, DemoError> {
    let robot_id = cfg.robot_id.clone();
    let source = Source::Sim {
        sim: Box::new(sim.clone()),
        robot,
        start_s: 0.0,
    };
    let model = model.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let thread_stop = Arc::clone(&stop);
    let id = robot_id.clone();
    let thread = std::thread::Builder::new()
        .name(format!("agent-{robot_id}"))
        .spawn(move || {
            let session = zenoh::Wait::wait(zenoh::open(zenoh)).map_err(|e| e.to_string())?;
            std::thread::sleep(phase);
            let stats = run_agent(&session, model, source, &cfg, thread_stop)
                .map_err(|e| format!("agent {id}: {e}"));
            std::thread::sleep(linger);
            let _ = zenoh::Wait::wait(session.close());
            stats
        })
        .map_err(|e| DemoError::Io(format!("agent thread: {e}")))?;
    Ok(AgentHandle {
        robot_id,
        stop,
        thread,
    })
}

/// What a demo run did (printed at the end, `--json`).
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// Robots.
    pub robots: usize,
    /// Arena seed.
    pub seed: u64,
    /// Frames per second per robot.
    pub rate_hz: f64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Frames processed, all robots.
    pub frames_processed: u64,
    /// Frames dropped because an agent fell behind, all robots.
    pub frames_dropped: u64,
    /// Observations published, all robots.
    pub observations_published: u64,
    /// Observations the server fused.
    pub observations_fused: u64,
    /// Messages the server rejected.
    pub rejected: u64,
    /// The fused map against the truth (objects seen at least 3 times).
    pub score: Score,
    /// The classifier alone, one view at a time.
    pub single_view: SingleView,
    /// The run second by second (issue #19: time to a right map).
    pub series: Vec<Progress>,
    /// Look requests the robots took as goals (`--active`).
    pub look_goals: u64,
    /// Segments the agents' background class took (`--background`): not published.
    pub background_rejected: u64,
    /// Frames whose pose the agents corrected against the floor plan's walls.
    pub frames_relocalised: u64,
    /// Seconds until 95 % of the true objects were resolved with their right class (none:
    /// never in the run).
    pub time_to_95_right_s: Option<f64>,
    /// A lockstep run's waits that ran out (none: not a lockstep run). With none, the run
    /// repeats exactly.
    pub lockstep_timeouts: Option<u64>,
    /// Process CPU time over wall time (1.0 = one core busy), when known.
    pub cpu_cores_used: Option<f64>,
    /// Per robot: id, frames processed, frames dropped, observations published.
    pub per_robot: Vec<(String, u64, u64, u64)>,
    /// The log folder.
    pub log_dir: PathBuf,
    /// The model used.
    pub model_id: String,
}

/// User plus system CPU time of this process (s), from `/proc/self/stat` (Linux; none
/// elsewhere). Clock ticks are taken as 100 per second, the Linux `USER_HZ`.
pub fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// A demo in progress: the server, the agents, the truth and the single-view score.
#[allow(missing_debug_implementations)]
pub struct Demo {
    /// The server.
    pub server: Running,
    /// The agents.
    pub agents: Vec<AgentHandle>,
    /// The simulation.
    pub sim: Simulation,
    /// Its true objects.
    pub truth: Vec<TruthObject>,
    /// Single-view score, fed by a subscriber on the server's session.
    pub single_view: Arc<Mutex<SingleView>>,
    _observer: zenoh::pubsub::Subscriber<()>,
    model: Model,
    started: Instant,
    cpu_at_start: Option<f64>,
    opts: DemoOptions,
    /// The simulated clock of a lockstep run.
    clock: Option<Arc<Lockstep>>,
}

/// Starts the server and the agents of `opts`.
pub async fn start(opts: DemoOptions) -> Result<Demo, DemoError> {
    if opts.robots == 0 || opts.robots > 64 {
        return Err(DemoError::Invalid(format!(
            "--robots {}: 1 to 64",
            opts.robots
        )));
    }
    if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0 && opts.rate_hz <= 30.0) {
        return Err(DemoError::Invalid(format!(
            "--rate {}: more than 0 and at most 30 frames/s",
            opts.rate_hz
        )));
    }
    if !(opts.duration_s.is_finite() && opts.duration_s > 0.0) {
        return Err(DemoError::Invalid(format!(
            "--duration {}: must be > 0",
            opts.duration_s
        )));
    }
    if !(1..=200).contains(&opts.objects) {
        return Err(DemoError::Invalid(format!(
            "--objects {}: 1 to 200",
            opts.objects
        )));
    }
    let (model, model_file) = {
        let (m, c) = (opts.model.clone(), opts.cache_dir.clone());
        let t = Training {
            background: opts.background,
            hard: opts.hard,
        };
        tokio::task::spawn_blocking(move || demo_model_with(m.as_deref(), &c, t))
            .await
            .map_err(|e| DemoError::Model(e.to_string()))??
    };
    let sim = simulation_of(&opts);
    let truth = truth_of(&sim);
    if let Some(path) = &opts.truth_out {
        let json = serde_json::to_vec_pretty(&sim.arena.ground_truth())
            .map_err(|e| DemoError::Io(e.to_string()))?;
        std::fs::write(path, json)
            .map_err(|e| DemoError::Io(format!("{}: {e}", path.display())))?;
    }
    let port = if opts.zenoh_port == 0 {
        free_port()?
    } else {
        opts.zenoh_port
    };
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = run_config(&opts, &sim, &model_file);
    let relocalise = run_relocalise(&opts, &sim);
    let server = app::start(ServeOptions {
        config,
        zenoh: zenoh_config(std::slice::from_ref(&endpoint), &[], None)?,
        replay: true,
        log: true,
        walls: opts.floorplan.then(|| sim.arena.floor_plan()),
    })
    .await?;
    let single_view = Arc::new(Mutex::new(SingleView::default()));
    let observer = {
        let (sv, truth) = (Arc::clone(&single_view), truth.clone());
        server
            .session()
            .declare_subscriber(keys::ALL_OBSERVATIONS)
            .callback(move |sample| {
                if let Ok(obs) = serde_json::from_slice::<Observation>(&sample.payload().to_bytes())
                {
                    sv.lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)
                        .add(&obs, &truth);
                }
            })
            .await
            .map_err(|e| DemoError::Zenoh(e.to_string()))?
    };
    let frames = (opts.duration_s * opts.rate_hz).ceil() as u64;
    let cpu_at_start = process_cpu_s();
    let started = Instant::now();
    let clock = opts.lockstep.then(|| {
        Arc::new(Lockstep::new(
            opts.robots,
            cartomatic_zenoh::now_ns(),
            LOCKSTEP_TIMEOUT,
        ))
    });
    let mut agents = Vec::with_capacity(opts.robots);
    for r in 0..opts.robots {
        let z = zenoh_config(&[], std::slice::from_ref(&endpoint), None)?;
        let mut cfg = AgentConfig::new(&Simulation::robot_id(r));
        cfg.perception = sim.config.perception();
        cfg.rate_hz = opts.rate_hz;
        cfg.max_frames = Some(frames);
        cfg.unpaced = opts.unpaced || opts.lockstep;
        cfg.look = opts.active.then(robot_agent::look::LookFollow::default);
        cfg.lockstep = clock.as_ref().map(|c| (Arc::clone(c), r));
        cfg.relocalise = relocalise.clone();
        let phase = if opts.lockstep {
            Duration::ZERO
        } else {
            Duration::from_secs_f64(r as f64 / (opts.robots as f64 * opts.rate_hz))
        };
        agents.push(spawn_agent_with(
            &sim,
            r,
            &model,
            z,
            cfg,
            phase,
            Duration::ZERO,
        )?);
    }
    Ok(Demo {
        server,
        agents,
        sim,
        truth,
        single_view,
        _observer: observer,
        model,
        started,
        cpu_at_start,
        opts,
        clock,
    })
}

impl Demo {
    /// The run's state now.
    pub fn sample(&self) -> Progress {
        self.sample_at(self.started.elapsed().as_secs_f64())
    }

    /// The run's state now, stamped `t_s`.
    fn sample_at(&self, t_s: f64) -> Progress {
        let objects = self.server.shared.world().objects(&ObjectFilter::default());
        let sv = self
            .single_view
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        Progress::of(t_s, &objects, &self.truth, &sv)
    }
}

/// One line of progress: frames, observations, objects and the accuracy so far.
pub fn progress_line(demo: &Demo) -> String {
    let (objects, robots, counts) = {
        let w = demo.server.shared.world();
        (w.objects(&ObjectFilter::default()), w.robots(), w.counts())
    };
    let frames: u64 = robots
        .iter()
        .filter_map(|r| r.status.as_ref())
        .map(|s| s.frames_processed)
        .sum();
    let dropped: u64 = robots
        .iter()
        .filter_map(|r| r.status.as_ref())
        .map(|s| s.frames_dropped)
        .sum();
    let s = score(&objects, &demo.truth, 3);
    let sv = demo
        .single_view
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .accuracy();
    format!(
        "{:>5.1} s  frames {frames} (dropped {dropped})  observations {}  objects {} \
         ({} resolved)  fused accuracy {:.1} % of {} seen ≥ 3 times  single view {:.1} %",
        demo.started.elapsed().as_secs_f64(),
        counts.fused,
        objects.len(),
        counts.resolved,
        100.0 * s.accuracy(),
        s.eligible,
        100.0 * sv,
    )
}

impl Demo {
    /// Waits for the agents, then until the server has fused everything they published (at
    /// most `settle`), prints progress on the way; stops the server and reports.
    pub async fn finish(self, settle: Duration) -> Result<DemoReport, DemoError> {
        let (report, server) = self.run_to_end(settle).await?;
        server.shutdown().await;
        Ok(report)
    }

    /// [`Demo::finish`] without stopping the server: the report and the running server.
    pub async fn run_to_end(
        mut self,
        settle: Duration,
    ) -> Result<(DemoReport, Running), DemoError> {
        let agents = std::mem::take(&mut self.agents);
        let mut last_print = Instant::now();
        let mut series = vec![self.sample_at(0.0)];
        let mut next_sample = Duration::from_secs(1);
        if let Some(clock) = self.clock.clone() {
            let conducted = self.conduct(&clock, &mut series).await;
            // Whatever happened, nobody waits on the clock any more.
            clock.stop();
            conducted?;
        }
        while agents.iter().any(|a| !a.is_finished()) {
            tokio::time::sleep(Duration::from_millis(100)).await;
            if self.clock.is_none() && self.started.elapsed() >= next_sample {
                series.push(self.sample());
                next_sample += Duration::from_secs(1);
            }
            if let Some(every) = self.opts.progress_every
                && last_print.elapsed() >= every
            {
                last_print = Instant::now();
                println!("{}", progress_line(&self));
            }
        }
        let mut per_robot = Vec::new();
        let (mut frames, mut dropped, mut published, mut goals, mut background) = (0, 0, 0, 0, 0);
        let mut relocalised = 0;
        for a in agents {
            let id = a.robot_id.clone();
            let st = a
                .join()
                .map_err(|e| DemoError::Invalid(format!("{id}: {e}")))?;
            frames += st.frames_processed;
            dropped += st.frames_dropped;
            published += st.observations_published;
            goals += st.look_goals;
            background += st.background_rejected;
            relocalised += st.frames_relocalised;
            per_robot.push((
                id,
                st.frames_processed,
                st.frames_dropped,
                st.observations_published,
            ));
        }
        let wall_s = self.started.elapsed().as_secs_f64();
        let lockstep_timeouts = self.clock.as_ref().map(|c| c.timeouts());
        let cpu = match (self.cpu_at_start, process_cpu_s()) {
            (Some(a), Some(b)) => Some((b - a) / wall_s.max(1e-9)),
            _ => None,
        };
        // Everything published reaches the server within `settle`: wait for the counters.
        let deadline = Instant::now() + settle;
        loop {
            let fused = self.server.shared.world().counts().fused;
            if fused >= published || Instant::now() >= deadline {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        if self.clock.is_none() {
            series.push(self.sample());
        }
        let (objects, counts) = {
            let w = self.server.shared.world();
            (w.objects(&ObjectFilter::default()), w.counts())
        };
        if let Some(path) = &self.opts.map_out {
            let json =
                serde_json::to_vec_pretty(&objects).map_err(|e| DemoError::Io(e.to_string()))?;
            std::fs::write(path, json)
                .map_err(|e| DemoError::Io(format!("{}: {e}", path.display())))?;
        }
        let single_view = self
            .single_view
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        let Demo {
            server,
            truth,
            model,
            opts,
            ..
        } = self;
        let rejected = server.shared.metrics.rejected_total();
        let report = DemoReport {
            robots: opts.robots,
            seed: opts.seed,
            rate_hz: opts.rate_hz,
            wall_s,
            frames_processed: frames,
            frames_dropped: dropped,
            observations_published: published,
            observations_fused: counts.fused,
            rejected,
            score: score(&objects, &truth, 3),
            single_view,
            look_goals: goals,
            background_rejected: background,
            frames_relocalised: relocalised,
            time_to_95_right_s: time_to_right(&series, truth.len(), 0.95),
            lockstep_timeouts,
            series,
            cpu_cores_used: cpu,
            per_robot,
            log_dir: opts.log_dir,
            model_id: model.model_id,
        };
        Ok((report, server))
    }
}

/// The longest a lockstep run waits for anything (an agent's frame, a message, the server).
const LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(30);

impl Demo {
    /// Drives a lockstep run ([`robot_agent::lockstep`]): each simulated second, the score is
    /// sampled and (active runs) the server's look requests go out and reach every agent;
    /// then the second's frames, each applied by the server before the next.
    async fn conduct(
        &self,
        clock: &Arc<Lockstep>,
        series: &mut Vec<Progress>,
    ) -> Result<(), DemoError> {
        let (rate, robots) = (self.opts.rate_hz, self.opts.robots);
        let frames = (self.opts.duration_s * rate).ceil() as u64;
        let shared = &self.server.shared;
        // What is published before a session is connected is lost: first, the server sees
        // every robot, and every following agent receives look requests.
        let online = || shared.world().robots().iter().filter(|r| r.online).count() >= robots;
        if !until(clock, &online).await {
            return Err(DemoError::Invalid(
                "lockstep: the robots did not come online".into(),
            ));
        }
        // Every agent follows in an active run: each must have watched its follower and
        // received a first message before the counts are taken.
        let mut base = Vec::new();
        if self.opts.active {
            let deadline = Instant::now() + clock.timeout();
            while clock.received().iter().any(|n| n.is_none_or(|n| n == 0)) {
                if Instant::now() >= deadline {
                    return Err(DemoError::Invalid(
                        "lockstep: the agents do not receive the look requests".into(),
                    ));
                }
                self.publish_looks().await?;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            // Any message of the warm-up still on its way lands before the counts are taken.
            tokio::time::sleep(Duration::from_millis(200)).await;
            base = clock.received().into_iter().flatten().collect();
        }
        // Everything published so far is applied: each robot's observations (reached the
        // world, whatever became of them) and its latest status.
        let applied = || {
            let w = shared.world();
            let robots = w.robots();
            let statuses = clock.status_stamps();
            clock.published().iter().enumerate().all(|(r, &published)| {
                let id = Simulation::robot_id(r);
                w.unique_observations(&id) >= published
                    && statuses.get(r).copied().flatten().is_none_or(|st| {
                        robots.iter().any(|i| {
                            i.robot_id == id && i.status.as_ref().is_some_and(|s| s.stamp_ns >= st)
                        })
                    })
            })
        };
        let mut looks = 0;
        let mut last_print = Instant::now();
        for k in 0..frames {
            let second = |k: u64| (k as f64 / rate).floor();
            if k == 0 || second(k) > second(k - 1) {
                let t = k as f64 / rate;
                if k > 0 {
                    series.push(self.sample_at(t));
                }
                if self.opts.active {
                    self.publish_looks().await?;
                    looks += 1;
                    let arrived = || {
                        clock
                            .received()
                            .iter()
                            .zip(&base)
                            .all(|(n, b)| n.is_some_and(|n| n >= b + looks))
                    };
                    if !until(clock, &arrived).await {
                        clock.count_timeout();
                        tracing::warn!(
                            frame = k,
                            "lockstep: look requests did not reach every agent in time"
                        );
                    }
                }
                if let Some(every) = self.opts.progress_every
                    && last_print.elapsed() >= every
                {
                    last_print = Instant::now();
                    println!("{:>5.1} s simulated  {}", t, progress_line(self));
                }
            }
            clock.grant(k);
            for r in 0..robots {
                clock.give_turn(r);
                let c = Arc::clone(clock);
                // A wait that ran out is counted by the clock.
                let _ = tokio::task::spawn_blocking(move || c.wait_done(r))
                    .await
                    .map_err(|e| DemoError::Invalid(format!("lockstep: {e}")))?;
                // Applied before the next robot publishes: the server sees one order.
                if !until(clock, &applied).await {
                    clock.count_timeout();
                    let w = shared.world();
                    tracing::warn!(
                        frame = k,
                        robot = r,
                        published = ?clock.published(),
                        reached = ?(0..robots).map(|r| w.unique_observations(&Simulation::robot_id(r))).collect::<Vec<_>>(),
                        statuses = ?clock.status_stamps(),
                        "lockstep: the server did not apply a robot's turn in time"
                    );
                }
            }
        }
        series.push(self.sample_at(frames as f64 / rate));
        Ok(())
    }

    async fn publish_looks(&self) -> Result<(), DemoError> {
        self.server
            .publish_look_requests()
            .await
            .map(|_| ())
            .map_err(|e| DemoError::Zenoh(e.to_string()))
    }
}

/// Polls `ready` until it holds (true) or the clock's timeout passes (false).
async fn until(clock: &Lockstep, ready: &impl Fn() -> bool) -> bool {
    let deadline = Instant::now() + clock.timeout();
    loop {
        if ready() {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        tokio::time::sleep(Duration::from_micros(250)).await;
    }
}

/// The first time in `series` at which `share` of the `truth` objects were resolved with their
/// right class.
pub fn time_to_right(series: &[Progress], truth: usize, share: f64) -> Option<f64> {
    let need = (share * truth as f64).ceil() as usize;
    series
        .iter()
        .find(|p| truth > 0 && p.right >= need)
        .map(|p| p.t_s)
}

/// The end-of-run table.
pub fn summary_table(r: &DemoReport) -> String {
    let s = &r.score;
    let mut t = String::new();
    let mut row = |k: &str, v: String| t.push_str(&format!("  {k:<44} {v}\n"));
    row("robots × rate", format!("{} × {} Hz", r.robots, r.rate_hz));
    row("wall time", format!("{:.1} s", r.wall_s));
    row(
        "frames processed (dropped)",
        format!("{} ({})", r.frames_processed, r.frames_dropped),
    );
    row(
        "observations published / fused",
        format!("{} / {}", r.observations_published, r.observations_fused),
    );
    row("messages rejected", r.rejected.to_string());
    row(
        "objects in the map (confirmed)",
        format!("{} ({})", s.objects, s.confirmed),
    );
    row(
        "true objects found",
        format!("{} of {}", s.truth_found, s.truth),
    );
    row(
        "objects seen ≥ 3 times",
        format!(
            "{} (correct {}, wrong {}, unresolved {})",
            s.eligible, s.correct, s.wrong, s.unresolved
        ),
    );
    row(
        "FUSED ACCURACY (seen ≥ 3 times)",
        format!("{:.1} %", 100.0 * s.accuracy()),
    );
    row(
        "single-view accuracy (best candidate)",
        format!(
            "{:.1} % of {} observations",
            100.0 * r.single_view.accuracy(),
            r.single_view.observations - r.single_view.unmatched
        ),
    );
    row(
        "observations on a true object (≤ 0.3 m)",
        format!(
            "{:.1} % of {}",
            100.0 * r.single_view.on_object_share(),
            r.single_view.observations
        ),
    );
    row(
        "position error, median / mean / max",
        format!(
            "{:.3} / {:.3} / {:.3} m",
            s.median_position_error_m, s.mean_position_error_m, s.max_position_error_m
        ),
    );
    row(
        "duplicates / false objects",
        format!("{} / {}", s.duplicates, s.false_objects),
    );
    row(
        "95 % of the objects right after",
        r.time_to_95_right_s
            .map_or("not reached".into(), |t| format!("{t:.0} s")),
    );
    row("look requests taken (--active)", r.look_goals.to_string());
    row(
        "segments taken as background (--background)",
        r.background_rejected.to_string(),
    );
    row(
        "frames relocalised against the walls (--hard)",
        r.frames_relocalised.to_string(),
    );
    if let Some(c) = r.cpu_cores_used {
        row("CPU (cores busy on average)", format!("{c:.2}"));
    }
    row("log", r.log_dir.display().to_string());
    t
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use cartomatic_proto::ClassProbability;

    fn obj(
        id: &str,
        xy: [f64; 2],
        class: Option<&str>,
        status: ObjectStatus,
        n: u64,
    ) -> FusedObject {
        FusedObject {
            id: id.into(),
            class: class.map(str::to_owned),
            confidence: 0.99,
            status,
            candidates: vec![ClassProbability {
                class: "red_ball".into(),
                probability: 0.99,
            }],
            position: [xy[0], xy[1], 0.1],
            position_covariance: [[0.0; 3]; 3],
            size: [0.2; 3],
            observations: n,
            robots: vec!["r1".into()],
            first_seen_ns: 0,
            last_seen_ns: 0,
        }
    }

    #[test]
    fn score_counts_correct_wrong_duplicates_and_false_objects() {
        let truth = vec![
            TruthObject {
                id: 1,
                class: 8,
                xy: [1.0, 1.0],
            },
            TruthObject {
                id: 2,
                class: 3,
                xy: [3.0, 1.0],
            },
            TruthObject {
                id: 3,
                class: 9,
                xy: [5.0, 1.0],
            },
        ];
        use ObjectStatus::*;
        let objects = vec![
            obj("a", [1.1, 1.0], Some("red_ball"), Resolved, 5),
            obj("b", [3.3, 1.0], Some("blue_box"), Resolved, 4),
            obj("c", [3.0, 1.1], Some("white_box"), Resolved, 2),
            obj("d", [8.0, 8.0], None, Ambiguous, 3),
            obj("e", [5.0, 1.0], None, Tentative, 1),
        ];
        let s = score(&objects, &truth, 3);
        assert_eq!((s.objects, s.confirmed, s.eligible), (5, 4, 3));
        assert_eq!((s.correct, s.wrong, s.unresolved), (1, 1, 1));
        assert_eq!((s.duplicates, s.false_objects, s.truth_found), (1, 1, 2));
        assert_eq!(s.far, 2);
        assert!((s.accuracy() - 1.0 / 3.0).abs() < 1e-12);
        // Three eligible errors: the median is the middle one, below the mean (one far).
        assert!(s.median_position_error_m > 0.0);
        assert!(s.median_position_error_m < s.mean_position_error_m);
        assert!(s.median_position_error_m < s.max_position_error_m);
    }

    #[test]
    fn the_embedded_database_trains_a_cached_model() {
        let dir =
            std::env::temp_dir().join(format!("cartomatic-demo-model-{}", std::process::id()));
        let (m1, f1) = demo_model(None, &dir).unwrap();
        assert!(f1.exists());
        let (m2, f2) = demo_model(None, &dir).unwrap();
        assert_eq!((m1.model_id, f1), (m2.model_id, f2));
        let _ = std::fs::remove_dir_all(dir);
    }
}
