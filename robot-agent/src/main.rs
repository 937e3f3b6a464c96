//! `robot-agent`: the Cartomatic agent that runs on each robot, and its tools.

use anyhow::{Context, Result, bail};
use cartomatic_perception::eval::{best_iou_per_object, mosd_object_id};
use cartomatic_perception::geometry::Extrinsic;
use cartomatic_perception::io::read_cloud;
use cartomatic_perception::{
    FloorMode, FrameResult, Perception, PerceptionConfig, PointCloud, SegmentationMode,
};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[path = "cli/classify.rs"]
mod classify_cli;
#[path = "cli/run.rs"]
mod run_cli;

/// Cartomatic robot agent: RGB-D perception, classification and publishing for one robot.
#[derive(Debug, Parser)]
#[command(name = "robot-agent", version, about, long_about = None)]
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
    /// Segment one point-cloud file (PCD or PLY) and print its objects and floor plane.
    Inspect(InspectArgs),
    /// Score segmentation against per-point labels (mOSD scheme): best IoU per labelled object.
    EvalSeg(EvalSegArgs),
    /// Time the whole perception pipeline per frame (file loading excluded).
    Bench(BenchArgs),
    /// Write one simulated RGB-D frame (camera frame, ground-truth object id as `label`).
    SimFrame(SimFrameArgs),
    /// Print the simulated arena's ground truth as JSON (objects and walls).
    SimTruth(SimTruthArgs),
    /// Build a labelled object database from simulated views through the real perception
    /// pipeline: features CSV, one PCD per segment, stratified train/test split.
    Dataset(DatasetArgs),
    /// Train a classifier (thesis chapters 3-4) on a features CSV or database folder and write
    /// a model file with its calibration table.
    Train(classify_cli::TrainArgs),
    /// Evaluate a model file on test data: per class items, CR and FP (multi-label) or correct
    /// (single-label), totals and the confusion matrix.
    Eval(classify_cli::EvalArgs),
    /// Train and evaluate every classifier and configuration of the thesis in one run, and print
    /// Tables 4.1, 5.2 and 5.4 to 5.7 as Markdown.
    Compare(classify_cli::CompareArgs),
    /// Time prediction per object of each classifier and split-and-merge training.
    BenchClassify(classify_cli::BenchClassifyArgs),
    /// Run the agent: frames from a source, perception, the model, placement, observations on
    /// Zenoh (`cartomatic/v1/robots/{id}/observations`), status at 1 Hz, a liveliness token.
    Run(Box<run_cli::RunArgs>),
}

#[derive(Debug, Args)]
struct DatasetArgs {
    /// First arena seed (arenas SEED .. SEED+ARENAS are used).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder (created).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Views per object instance (14 gives about 900 samples, like the thesis's 906).
    #[arg(long, default_value_t = 14)]
    views: usize,
    /// Number of arenas (30 objects each, 3 per class).
    #[arg(long, default_value_t = 3)]
    arenas: usize,
    /// Least share of a segment's points that must belong to its object.
    #[arg(long, default_value_t = 0.8)]
    min_purity: f64,
    /// Also write the split features of §2.4 down to this level (1: none).
    #[arg(long, default_value_t = 1)]
    split_levels: u32,
    /// Do not write one PCD per segment (only the CSVs and the summary).
    #[arg(long)]
    no_pcd: bool,
}

/// Options that pick a simulated arena.
#[derive(Debug, Args)]
struct SimArgs {
    /// Arena seed: the same seed gives the same arena, robots and frames.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of objects (spread over the ten classes in turn).
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Number of robots.
    #[arg(long, default_value_t = 7)]
    robots: usize,
}

impl SimArgs {
    fn simulation(&self) -> cartomatic_sim::Simulation {
        let mut c = cartomatic_sim::SimConfig::default();
        c.arena.objects = self.objects;
        c.robots = self.robots.max(1);
        cartomatic_sim::Simulation::new(self.seed, &c)
    }
}

#[derive(Debug, Args)]
struct SimFrameArgs {
    #[command(flatten)]
    sim: SimArgs,
    /// Robot whose camera renders the frame (r1 … rN).
    #[arg(long, default_value = "r1")]
    robot: String,
    /// Simulation time (s).
    #[arg(long, default_value_t = 0.0)]
    time: f32,
    /// Output PCD (binary, with a `label` field).
    #[arg(long, value_name = "FILE.pcd")]
    out: PathBuf,
    /// Also write a PNG: colour on the left, ground-truth ids on the right.
    #[arg(long, value_name = "FILE.png")]
    preview: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct SimTruthArgs {
    #[command(flatten)]
    sim: SimArgs,
}

/// Perception options shared by the commands.
#[derive(Debug, Args)]
struct PerceptionArgs {
    /// TOML file of perception parameters (`[floor]`, `[segmentation]`, `[segmentation.edge]`);
    /// the flags below override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Camera pose in base_link as x,y,z,roll,pitch,yaw (m, rad; camera body frame, x forward,
    /// positive pitch looks down). With it, floor removal is calibrated (height < 2.5 cm); without
    /// it, the floor is the dominant support plane found by RANSAC.
    #[arg(long, value_name = "X,Y,Z,ROLL,PITCH,YAW", allow_hyphen_values = true)]
    extrinsic: Option<Extrinsic>,
    /// Largest gap (m) between two points of one object.
    #[arg(long, value_name = "M")]
    gap: Option<f64>,
    /// Smallest object kept (points).
    #[arg(long, value_name = "N")]
    min_points: Option<usize>,
    /// Largest object kept (points).
    #[arg(long, value_name = "N")]
    max_points: Option<usize>,
    /// Segmentation algorithm: connectivity (thesis §2.1) or edge-aware (also splits at concave
    /// creases).
    #[arg(long, value_name = "MODE")]
    segmentation: Option<SegmentationMode>,
    /// Keep the floor (no floor removal).
    #[arg(long, conflicts_with = "extrinsic")]
    no_floor: bool,
}

impl PerceptionArgs {
    fn config(&self) -> Result<PerceptionConfig> {
        let mut c = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                toml::from_str::<PerceptionConfig>(&text)
                    .with_context(|| format!("invalid config {}", path.display()))?
            }
            None => PerceptionConfig::default(),
        };
        if let Some(g) = self.gap {
            if !(g > 0.0 && g.is_finite()) {
                bail!("--gap must be a positive number of metres, got {g}");
            }
            c.segmentation.gap_m = g;
        }
        if let Some(n) = self.min_points {
            c.segmentation.min_points = n;
        }
        if let Some(n) = self.max_points {
            c.segmentation.max_points = n;
        }
        if let Some(m) = self.segmentation {
            c.segmentation.mode = m;
        }
        Ok(c)
    }

    fn floor_mode(&self) -> FloorMode {
        match (&self.extrinsic, self.no_floor) {
            (_, true) => FloorMode::Disabled,
            (Some(e), false) => FloorMode::Calibrated(e.robot_from_camera()),
            (None, false) => FloorMode::Auto,
        }
    }
}

#[derive(Debug, Args)]
struct InspectArgs {
    /// Point-cloud file: PCD (ascii, binary, binary_compressed) or PLY.
    file: PathBuf,
    #[command(flatten)]
    perception: PerceptionArgs,
    /// Print one JSON document {"floor": {...}, "objects": [...]} instead of a table.
    #[arg(long)]
    json: bool,
    /// With --json, include each object's point indices (0-based, in the file's point order).
    #[arg(long, requires = "json")]
    with_indices: bool,
    /// Write a PNG of the organized image with each object in its own colour.
    #[arg(long, value_name = "OUT.png")]
    preview: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct EvalSegArgs {
    /// Labelled PCD files (a `label` field; mOSD scheme: object id = label / 10 for labels ≥ 20).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    #[command(flatten)]
    perception: PerceptionArgs,
    /// IoU at which an object counts as recovered.
    #[arg(long, default_value_t = 0.7)]
    iou: f64,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct BenchArgs {
    /// Point-cloud files, each timed separately.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    #[command(flatten)]
    perception: PerceptionArgs,
    /// Timed runs per file (after 3 warm-up runs).
    #[arg(long, default_value_t = 50)]
    iterations: usize,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let log_format = cli.log_format;
    cartomatic_zenoh::logging::init(log_format, "info");
    let result = match cli.command {
        Command::Inspect(a) => inspect(a),
        Command::EvalSeg(a) => eval_seg(a),
        Command::Bench(a) => bench(a),
        Command::SimFrame(a) => sim_frame(a),
        Command::SimTruth(a) => sim_truth(a),
        Command::Dataset(a) => dataset(a),
        Command::Train(a) => classify_cli::train(a),
        Command::Eval(a) => classify_cli::eval(a),
        Command::Compare(a) => classify_cli::compare(a),
        Command::BenchClassify(a) => classify_cli::bench_classify(a),
        Command::Run(a) => run_cli::run(*a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            cartomatic_zenoh::logging::fatal(log_format, &format_args!("{e:#}"));
            std::process::ExitCode::FAILURE
        }
    }
}

fn load(path: &Path) -> Result<PointCloud> {
    read_cloud(path).with_context(|| format!("cannot load {}", path.display()))
}

fn inspect(a: InspectArgs) -> Result<()> {
    let cloud = load(&a.file)?;
    let mut perception = Perception::new(a.perception.config()?);
    let mut frame = perception.process(&cloud, &a.perception.floor_mode());
    if let Some(out) = &a.preview {
        let file = std::fs::File::create(out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        let indices: Vec<Vec<u32>> = frame.objects.iter().map(|o| o.indices.clone()).collect();
        cartomatic_perception::preview::write_png(
            std::io::BufWriter::new(file),
            &cloud,
            perception.kept(),
            &indices,
            perception.config.floor.max_range_m,
        )
        .with_context(|| format!("cannot write preview {}", out.display()))?;
    }
    if !a.with_indices {
        for o in &mut frame.objects {
            o.indices.clear();
        }
    }
    let mut stdout = std::io::stdout().lock();
    if a.json {
        let doc = serde_json::json!({
            "file": a.file.display().to_string(),
            "points": cloud.len(),
            "finite_points": cloud.finite_count(),
            "width": cloud.width,
            "height": cloud.height,
            "floor": frame.floor,
            "objects": frame.objects,
        });
        serde_json::to_writer_pretty(&mut stdout, &doc)?;
        writeln!(stdout)?;
    } else {
        print_table(&mut stdout, &a.file, &cloud, &frame)?;
    }
    Ok(())
}

fn print_table(
    out: &mut impl Write,
    file: &Path,
    cloud: &PointCloud,
    frame: &FrameResult,
) -> Result<()> {
    writeln!(
        out,
        "{}: {}×{} ({} points, {} finite)",
        file.display(),
        cloud.width,
        cloud.height,
        cloud.len(),
        cloud.finite_count()
    )?;
    let f = &frame.floor;
    match (&f.plane, f.camera_height_m, f.camera_tilt_rad) {
        (Some(p), Some(h), Some(t)) => writeln!(
            out,
            "floor ({}): normal [{:.3}, {:.3}, {:.3}] d {:.3}  camera height {:.3} m  tilt {:.1}°  removed {}  kept {}",
            f.mode,
            p.normal[0],
            p.normal[1],
            p.normal[2],
            p.d,
            h,
            t.to_degrees(),
            f.removed,
            f.kept
        )?,
        _ => writeln!(out, "floor ({}): none found; kept {}", f.mode, f.kept)?,
    }
    writeln!(
        out,
        "{:>3} {:>7}  {:>22}  {:>17}  {:>17}  {:>20}  {:>20}",
        "#", "points", "centroid (m)", "size (m)", "spread (m)", "hsv mean", "hsv variance"
    )?;
    for (k, o) in frame.objects.iter().enumerate() {
        let g = &o.features;
        writeln!(
            out,
            "{:>3} {:>7}  {:>6.3} {:>7.3} {:>7.3}  {:>5.3} {:>5.3} {:>5.3}  {:>5.3} {:>5.3} {:>5.3}  {:>6.3} {:>6.3} {:>6.3}  {:>6.4} {:>6.4} {:>6.4}",
            k,
            o.point_count,
            o.centroid[0],
            o.centroid[1],
            o.centroid[2],
            g.size[0],
            g.size[1],
            g.size[2],
            g.std_dev[0],
            g.std_dev[1],
            g.std_dev[2],
            g.hsv_mean[0],
            g.hsv_mean[1],
            g.hsv_mean[2],
            g.hsv_var[0],
            g.hsv_var[1],
            g.hsv_var[2]
        )?;
    }
    writeln!(out, "{} objects", frame.objects.len())?;
    Ok(())
}

fn eval_seg(a: EvalSegArgs) -> Result<()> {
    let config = a.perception.config()?;
    let mode = a.perception.floor_mode();
    let mut perception = Perception::new(config.clone());
    let mut files = Vec::new();
    let (mut total, mut recovered) = (0usize, 0usize);
    for path in &a.files {
        let cloud = load(path)?;
        let Some(labels) = &cloud.labels else {
            bail!("{} has no label field to evaluate against", path.display());
        };
        let frame = perception.process(&cloud, &mode);
        let segments: Vec<Vec<u32>> = frame.objects.into_iter().map(|o| o.indices).collect();
        let scores = best_iou_per_object(labels, &segments, mosd_object_id);
        let rec = scores.iter().filter(|s| s.best_iou >= a.iou).count();
        total += scores.len();
        recovered += rec;
        files.push(serde_json::json!({
            "file": path.display().to_string(),
            "objects": scores.len(),
            "recovered": rec,
            "segments": segments.len(),
            "best_iou": scores.iter().map(|s| (s.best_iou * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        }));
    }
    let mut stdout = std::io::stdout().lock();
    if a.json {
        let doc = serde_json::json!({
            "segmentation": config.segmentation.mode,
            "gap_m": config.segmentation.gap_m,
            "iou": a.iou,
            "files": files,
            "total_objects": total,
            "recovered": recovered,
        });
        serde_json::to_writer_pretty(&mut stdout, &doc)?;
        writeln!(stdout)?;
    } else {
        for f in &files {
            writeln!(
                stdout,
                "{:<50} {:>2}/{:<2} segments {:>3}  best IoU {}",
                f["file"].as_str().unwrap_or_default(),
                f["recovered"],
                f["objects"],
                f["segments"],
                f["best_iou"]
            )?;
        }
        writeln!(
            stdout,
            "recovered {recovered} of {total} objects at IoU ≥ {}",
            a.iou
        )?;
    }
    Ok(())
}

fn bench(a: BenchArgs) -> Result<()> {
    if a.iterations == 0 {
        bail!("--iterations must be at least 1");
    }
    let config = a.perception.config()?;
    let mode = a.perception.floor_mode();
    let mut perception = Perception::new(config);
    let mut files = Vec::new();
    for path in &a.files {
        let cloud = load(path)?;
        let mut objects = 0;
        for _ in 0..3 {
            objects = perception.process(&cloud, &mode).objects.len();
        }
        let mut ms: Vec<f64> = (0..a.iterations)
            .map(|_| {
                let t = Instant::now();
                let frame = perception.process(&cloud, &mode);
                std::hint::black_box(&frame);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        let q = |f: f64| ms[((ms.len() - 1) as f64 * f).round() as usize];
        files.push(serde_json::json!({
            "file": path.display().to_string(),
            "points": cloud.len(),
            "median_ms": q(0.5),
            "p90_ms": q(0.9),
            "objects": objects,
        }));
    }
    let mut stdout = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(
            &mut stdout,
            &serde_json::json!({"tool": "cartomatic", "files": files}),
        )?;
        writeln!(stdout)?;
    } else {
        for f in &files {
            writeln!(
                stdout,
                "{:<60} {:>7} points  median {:>7.3} ms  p90 {:>7.3} ms  {} objects",
                f["file"].as_str().unwrap_or_default(),
                f["points"],
                f["median_ms"].as_f64().unwrap_or_default(),
                f["p90_ms"].as_f64().unwrap_or_default(),
                f["objects"]
            )?;
        }
    }
    Ok(())
}

fn sim_frame(a: SimFrameArgs) -> Result<()> {
    let sim = a.sim.simulation();
    let Some(r) = sim.robot_index(&a.robot) else {
        bail!(
            "unknown robot {:?}: this arena has r1 … r{}",
            a.robot,
            sim.robots.len()
        );
    };
    if !a.time.is_finite() || a.time < 0.0 {
        bail!(
            "--time must be a non-negative number of seconds, got {}",
            a.time
        );
    }
    let frame = sim.frame(r, a.time);
    cartomatic_perception::io::write_pcd(&a.out, &frame.cloud)
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    if let Some(out) = &a.preview {
        let file = std::fs::File::create(out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        cartomatic_perception::preview::write_labels_png(
            std::io::BufWriter::new(file),
            &frame.cloud,
        )
        .with_context(|| format!("cannot write preview {}", out.display()))?;
    }
    let p = frame.true_pose;
    let q = frame.reported_pose;
    eprintln!(
        "{} at t={} s: true pose ({:.3}, {:.3}, {:.1}°), reported ({:.3}, {:.3}, {:.1}°); {} finite points -> {}",
        a.robot,
        a.time,
        p.x,
        p.y,
        p.yaw.to_degrees(),
        q.x,
        q.y,
        q.yaw.to_degrees(),
        frame.cloud.finite_count(),
        a.out.display()
    );
    Ok(())
}

fn sim_truth(a: SimTruthArgs) -> Result<()> {
    let sim = a.sim.simulation();
    let mut stdout = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut stdout, &sim.arena.ground_truth())?;
    writeln!(stdout)?;
    Ok(())
}

fn dataset(a: DatasetArgs) -> Result<()> {
    use cartomatic_perception::features::FEATURE_NAMES;
    use cartomatic_sim::CLASSES as THESIS_CLASSES;
    use cartomatic_sim::dataset::{DatasetConfig, build, one_nn_accuracy};
    if a.views == 0 || a.arenas == 0 {
        bail!("--views and --arenas must be at least 1");
    }
    if !(0.0..=1.0).contains(&a.min_purity) {
        bail!("--min-purity must be within 0 and 1, got {}", a.min_purity);
    }
    if !(1..=6).contains(&a.split_levels) {
        bail!(
            "--split-levels must be within 1 and 6, got {}",
            a.split_levels
        );
    }
    let config = DatasetConfig {
        seed: a.seed,
        arenas: a.arenas,
        views: a.views,
        min_purity: a.min_purity,
        split_levels: a.split_levels,
        ..DatasetConfig::default()
    };
    let sim_config = cartomatic_sim::SimConfig::default();
    let bar = indicatif::ProgressBar::new((a.arenas * sim_config.arena.objects * a.views) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} views  {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let (samples, report) = build(&config, &sim_config, |done, _| {
        bar.set_position(done as u64)
    });
    bar.finish_and_clear();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let mut header: Vec<String> = vec!["label".into()];
    header.extend(FEATURE_NAMES.iter().map(|n| n.to_string()));
    for level in 2..=a.split_levels {
        for index in 0..(1u32 << (level - 1)) {
            header.extend(
                FEATURE_NAMES
                    .iter()
                    .map(|n| format!("l{level}p{index}_{n}")),
            );
        }
    }
    header.extend(["seed", "object", "view", "distance_m", "purity", "split"].map(String::from));
    let row = |s: &cartomatic_sim::dataset::Sample| -> String {
        let mut cells: Vec<String> = vec![THESIS_CLASSES[s.class].to_string()];
        cells.extend(s.features.iter().chain(&s.split).map(|v| format!("{v:.6}")));
        cells.extend([
            s.seed.to_string(),
            s.object.to_string(),
            s.view.to_string(),
            format!("{:.3}", s.distance_m),
            format!("{:.3}", s.purity),
            if s.train { "train" } else { "test" }.to_string(),
        ]);
        cells.join(",")
    };
    for (name, keep) in [("features.csv", 0u8), ("train.csv", 1), ("test.csv", 2)] {
        let path = a.out.join(name);
        let mut text = header.join(",") + "\n";
        for s in samples
            .iter()
            .filter(|s| keep == 0 || (keep == 1) == s.train)
        {
            text += &row(s);
            text.push('\n');
        }
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if !a.no_pcd {
        for s in &samples {
            let dir = a.out.join(THESIS_CLASSES[s.class]);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let path = dir.join(format!("s{}_o{}_v{}.pcd", s.seed, s.object, s.view));
            cartomatic_perception::io::write_pcd(&path, &s.cloud)
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
    }
    let accuracy = one_nn_accuracy(&samples);
    let summary = serde_json::json!({
        "config": {"seed": a.seed, "arenas": a.arenas, "views": a.views, "min_purity": a.min_purity, "split_levels": a.split_levels},
        "report": report,
        "samples": samples.len(),
        "one_nn_test_accuracy": accuracy,
    });
    let path = a.out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!(
        "{} samples ({} train, {} test) from {} views; {} not found, {} impure; 1-NN test accuracy {}",
        samples.len(),
        report.train,
        report.test,
        report.views,
        report.not_found,
        report.impure,
        accuracy.map_or("n/a".into(), |v| format!("{:.1} %", 100.0 * v))
    );
    for (class, n) in &report.per_class {
        println!("  {class:<16} {n}");
    }
    Ok(())
}
