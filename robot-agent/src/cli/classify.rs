//! The classifier commands: `train`, `eval` and `compare` (thesis chapters 3-5).

use anyhow::{Context, Result, bail};
use cartomatic_classify::classomatic::{ClassomaticParams, Frontier};
use cartomatic_classify::model::{ClassifierSpec, Model, Trained};
use cartomatic_classify::rbf::RbfParams;
use cartomatic_classify::report::Report;
use cartomatic_classify::split_merge::SplitMergeParams;
use cartomatic_classify::svm::SvmParams;
use cartomatic_classify::{Dataset, FeatureSets};
use clap::{Args, ValueEnum};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training data: a CSV (`label` column, numeric feature columns) or a database folder
    /// from `robot-agent dataset` (its `train.csv` is used).
    #[arg(long, value_name = "CSV|DIR")]
    data: PathBuf,
    /// rbf (conventional learning, §3.4), rbf-split-merge (§3.5), classomatic (chapter 4) or
    /// svm (§5.4).
    #[arg(long)]
    classifier: String,
    /// A parameter as key=value, repeatable; dotted keys reach nested ones. rbf:
    /// sigma_coefficient (2.1), tolerance (0.15), threshold (0.5, × σ), learning_rate (0.51),
    /// epochs (5), min_sigma. rbf-split-merge: min_points (10), k (4.5, for a 3-D set),
    /// min_sigma, preset (auto|thesis|scaled: auto is the thesis's settings for the 12 thesis
    /// features, radii and widths scaled with each set's dimension otherwise).
    /// classomatic: distance (mahalanobis|euclidean), covariance (general|class-based),
    /// weighting (true|false), frontier.method (whole|closest-dissimilar|support-vectors),
    /// frontier.erosion_rounds, frontier.svm.*. svm: sigma (1), scaled (false), preset
    /// (auto|thesis|scaled: auto keeps σ = 1 for the 12 thesis features, else scikit-learn's
    /// gamma="scale"), c (1), tolerance, max_iterations.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    params: Vec<String>,
    /// Feature-set sizes in column order (default: 3,3,3,3 for the 12 features, else one set).
    #[arg(long, value_name = "N,N,...")]
    feature_sets: Option<String>,
    /// Use split-level feature columns (§2.4) down to this level (1: whole-object features).
    #[arg(long, default_value_t = 1)]
    levels: u32,
    /// Folds of the cross-validation that measures the calibration table (< 2: on the
    /// training set itself).
    #[arg(long, default_value_t = 5)]
    folds: usize,
    /// Seed of the fold assignment.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output model file (JSON).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Format {
    Table,
    Md,
    Json,
    Csv,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A model file from `robot-agent train`.
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// Test data: a CSV or a database folder (its `test.csv` is used).
    #[arg(long, value_name = "CSV|DIR")]
    data: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Also write the confusion matrix as an SVG.
    #[arg(long, value_name = "FILE")]
    confusion_svg: Option<PathBuf>,
    /// Read a multi-label model's best score only (the single-label mode of §3.3).
    #[arg(long)]
    single_label: bool,
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Training data (CSV or database folder: `train.csv`).
    #[arg(long = "train", value_name = "CSV|DIR")]
    train: PathBuf,
    /// Test data (CSV or database folder: `test.csv`).
    #[arg(long = "test", value_name = "CSV|DIR")]
    test: PathBuf,
    /// Write the Markdown here as well as to standard output.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// A CSV, or `file` inside a database folder.
fn load(path: &Path, file: &str) -> Result<Dataset> {
    let path = if path.is_dir() {
        path.join(file)
    } else {
        path.to_path_buf()
    };
    Dataset::load_csv(&path).with_context(|| format!("loading {}", path.display()))
}

fn sets_for(data: &Dataset, arg: Option<&str>) -> Result<FeatureSets> {
    Ok(match arg {
        Some(s) => FeatureSets::parse(s, data.dim)?,
        None => FeatureSets::default_for(data.dim),
    })
}

pub fn train(a: TrainArgs) -> Result<()> {
    let data = load(&a.data, "train.csv")?.up_to_level(a.levels);
    let spec = ClassifierSpec::parse(&a.classifier, &a.params)?;
    let sets = sets_for(&data, a.feature_sets.as_deref())?;
    let bar = indicatif::ProgressBar::new(a.folds.max(1) as u64 + 1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(format!(
        "training {} (folds, then the final model)",
        spec.name()
    ));
    let started = std::time::Instant::now();
    let model = Model::train(&data, &spec, &sets, a.folds, a.seed, |done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    model.save(&a.out)?;
    println!(
        "{} on {} samples ({} classes, {} features in sets {:?}) in {:.2} s -> {}",
        model.classifier(),
        data.len(),
        data.classes.len(),
        data.dim,
        sets.0,
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    println!("model_id {}", model.model_id);
    print!("{}", summary(&model));
    Ok(())
}

/// What was learnt: σ per network (Table 5.2), Gaussians, frontier or support vectors.
fn summary(model: &Model) -> String {
    let mut s = String::new();
    match &model.trained {
        Trained::Rbf(m) => {
            let _ = writeln!(
                s,
                "σ per network (eq. 3.6 × {}; normalised units), nodes:",
                m.params.sigma_coefficient
            );
            for (c, nets) in m.networks.iter().enumerate() {
                let _ = write!(s, "  {:16}", model.classes[c]);
                for n in nets {
                    let _ = write!(s, " {:>8.4} ({:>3})", n.sigma, n.nodes());
                }
                let _ = writeln!(s);
            }
        }
        Trained::RbfSplitMerge(m) => {
            let _ = writeln!(s, "Gaussians per network (k = {}):", m.params.k);
            for (c, nets) in m.networks.iter().enumerate() {
                let counts: Vec<usize> = nets.iter().map(|n| n.gaussians.len()).collect();
                let _ = writeln!(s, "  {:16} {counts:?}", model.classes[c]);
            }
        }
        Trained::Classomatic(m) => {
            let _ = writeln!(s, "frontier points: {}", m.frontier_size());
        }
        Trained::Svm(m) => {
            let _ = writeln!(s, "support vectors: {}", m.support_vectors().len());
        }
    }
    s
}

pub fn eval(a: EvalArgs) -> Result<()> {
    let model = Model::load(&a.model)?;
    let data = load(&a.data, "test.csv")?
        .select(&model.feature_names)
        .context("the test data lacks the model's features")?;
    let report = Report::evaluate(&model, &data, a.single_label)?;
    match a.format {
        Format::Table => print!("{}", report.table()),
        Format::Md => print!("{}", report.markdown()),
        Format::Json => println!("{}", serde_json::to_string_pretty(&report)?),
        Format::Csv => print!("{}", report.csv()),
    }
    if let Some(svg) = &a.confusion_svg {
        std::fs::write(svg, report.confusion_svg())
            .with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok(())
}

/// One trained configuration of `compare`.
struct Run {
    label: String,
    model: Model,
    report: Report,
    single: Option<Report>,
}

fn run(label: &str, spec: ClassifierSpec, train: &Dataset, test: &Dataset) -> Result<Run> {
    let sets = FeatureSets::default_for(train.dim);
    let model = Model::train(train, &spec, &sets, 0, 0, |_, _| {})
        .with_context(|| format!("training {label}"))?;
    let report = Report::evaluate(&model, test, false)?;
    let single = model
        .multi_label
        .then(|| Report::evaluate(&model, test, true))
        .transpose()?;
    Ok(Run {
        label: label.to_string(),
        model,
        report,
        single,
    })
}

/// Per-class CR/FP (or correct) of several runs side by side, as Tables 5.4-5.7.
fn side_by_side(runs: &[&Run]) -> String {
    let mut s = String::from("| class | items |");
    let mut rule = String::from("|---|---:|");
    for r in runs {
        if r.report.multi_label {
            let _ = write!(s, " {} CR | {} FP |", r.label, r.label);
            rule.push_str("---:|---:|");
        } else {
            let _ = write!(s, " {} |", r.label);
            rule.push_str("---:|");
        }
    }
    let _ = writeln!(s, "\n{rule}");
    let Some(first) = runs.first() else {
        return s;
    };
    for (k, line) in first.report.per_class.iter().enumerate() {
        let _ = write!(s, "| {} | {} |", line.class, line.items);
        for r in runs {
            let l = &r.report.per_class[k];
            if r.report.multi_label {
                let _ = write!(s, " {} | {} |", l.correct, l.multi_labeled);
            } else {
                let _ = write!(s, " {} |", l.correct);
            }
        }
        let _ = writeln!(s);
    }
    let _ = write!(s, "| **TOTAL** | **{}** |", first.report.items);
    for r in runs {
        if r.report.multi_label {
            let _ = write!(
                s,
                " **{}** | **{}** |",
                r.report.correct, r.report.multi_labeled
            );
        } else {
            let _ = write!(s, " **{}** |", r.report.correct);
        }
    }
    let _ = write!(s, "\n| correct (%) | |");
    for r in runs {
        if r.report.multi_label {
            let _ = write!(s, " {:.2} | |", 100.0 * r.report.correct_rate);
        } else {
            let _ = write!(s, " {:.2} |", 100.0 * r.report.correct_rate);
        }
    }
    if runs.iter().any(|r| r.report.multi_label) {
        let _ = write!(s, "\n| false positive (FP / CR, %) | |");
        for r in runs {
            if r.report.multi_label {
                let _ = write!(s, " | {:.2} |", 100.0 * r.report.false_positive_rate);
            } else {
                let _ = write!(s, " |");
            }
        }
    }
    s.push('\n');
    s
}

pub fn compare(a: CompareArgs) -> Result<()> {
    let train = load(&a.train, "train.csv")?;
    let test = load(&a.test, "test.csv")?.with_classes(&train.classes)?;
    let (train1, test1) = (train.up_to_level(1), test.up_to_level(1));
    if test1.feature_names != train1.feature_names {
        bail!("train and test data have different feature columns");
    }
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Classifier comparison (thesis Tables 4.1, 5.2, 5.4-5.7)\n\nTraining data: `{}` ({} samples), test data: `{}` ({} samples), {} classes, {} features.\nGenerated by `robot-agent compare --train {} --test {}`.\n",
        a.train.display(),
        train1.len(),
        a.test.display(),
        test1.len(),
        train1.classes.len(),
        train1.dim,
        a.train.display(),
        a.test.display()
    );
    let bar = indicatif::ProgressBar::new(15);
    let step = |msg: &str| {
        bar.set_message(msg.to_string());
        bar.inc(1);
    };
    let rbf = |c: f64| {
        ClassifierSpec::Rbf(RbfParams {
            sigma_coefficient: c,
            ..RbfParams::default()
        })
    };
    let sm = |k: f64| {
        ClassifierSpec::RbfSplitMerge(SplitMergeParams {
            k,
            ..SplitMergeParams::default()
        })
    };
    step("rbf 2.1");
    let conv1 = run("conventional σ×2.1", rbf(2.1), &train1, &test1)?;
    step("rbf 8");
    let conv2 = run("conventional σ×8", rbf(8.0), &train1, &test1)?;
    step("split-merge 4.5");
    let novel1 = run("split-merge k=4.5", sm(4.5), &train1, &test1)?;
    step("split-merge 5.5");
    let novel2 = run("split-merge k=5.5", sm(5.5), &train1, &test1)?;

    if let Trained::Rbf(m) = &conv1.model.trained {
        let _ = writeln!(
            md,
            "## Table 5.2: σ estimated per network (eq. 3.6, before the coefficient; normalised units)\n"
        );
        let _ = writeln!(
            md,
            "| class | size | spread | colour | colour variance |\n|---|---:|---:|---:|---:|"
        );
        for (c, nets) in m.networks.iter().enumerate() {
            let _ = write!(md, "| {} |", train1.classes[c]);
            for n in nets {
                let _ = write!(md, " {:.4} |", n.sigma / m.params.sigma_coefficient);
            }
            let _ = writeln!(md);
        }
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "## Table 5.4: conventional learning, two configurations (Table 5.3)\n\n{}",
        side_by_side(&[&conv1, &conv2])
    );
    let _ = writeln!(
        md,
        "## Table 5.5: split-and-merge learning, two configurations\n\n{}",
        side_by_side(&[&novel1, &novel2])
    );
    // Table 5.6 pairs the configurations of the two algorithms whose correct rates are closest.
    let (novel, conv) = [
        (&novel1, &conv1),
        (&novel1, &conv2),
        (&novel2, &conv1),
        (&novel2, &conv2),
    ]
    .into_iter()
    .min_by(|a, b| {
        let gap = |(n, c): &(&Run, &Run)| (n.report.correct_rate - c.report.correct_rate).abs();
        gap(a).total_cmp(&gap(b))
    })
    .unwrap_or((&novel1, &conv2));
    let _ = writeln!(
        md,
        "## Table 5.6: the two learning algorithms at similar correct recognition\n\nThe pair of configurations with the closest correct rates. False positives: {:.2} % against {:.2} % (ratio {:.2}).\n\n{}",
        100.0 * novel.report.false_positive_rate,
        100.0 * conv.report.false_positive_rate,
        novel.report.false_positive_rate / conv.report.false_positive_rate.max(1e-12),
        side_by_side(&[novel, conv])
    );

    // Classomatic: the eight configurations of Table 4.1 (whole training set), then frontiers.
    let mut table41 = String::from(
        "| # | distance | covariance | sub-part weighting | correct (%) |\n|---:|---|---|---|---:|\n",
    );
    let leveled = train.up_to_level(u32::MAX);
    let test_leveled = test.up_to_level(u32::MAX);
    let has_levels = leveled.dim > train1.dim;
    for (k, p) in ClassomaticParams::table_4_1() {
        step(&format!("classomatic #{k}"));
        let (tr, te) = if p.weighting && has_levels {
            (&leveled, &test_leveled)
        } else {
            (&train1, &test1)
        };
        let r = run(
            &format!("#{k}"),
            ClassifierSpec::Classomatic(p.clone()),
            tr,
            te,
        )?;
        let _ = writeln!(
            table41,
            "| {k} | {:?} | {:?} | {} | {:.2} |",
            p.distance,
            p.covariance,
            if p.weighting { "✓" } else { "✗" },
            100.0 * r.report.correct_rate
        );
    }
    let _ = writeln!(
        md,
        "## Table 4.1: Classomatic's eight configurations (whole training set as frontier{})\n\n{table41}",
        if has_levels {
            "; weighted configurations use the split-level columns"
        } else {
            "; no split-level columns in the data, so weighting scales all distances alike"
        }
    );
    let best = ClassomaticParams::default();
    let mut frontier_rows = String::from("| frontier | points | correct (%) |\n|---|---:|---:|\n");
    let mut classomatic_main = None;
    for (label, frontier) in [
        ("whole training set", Frontier::Whole),
        (
            "closest dissimilar (Alg. 5), no erosion",
            Frontier::ClosestDissimilar { erosion_rounds: 0 },
        ),
        (
            "closest dissimilar, 2 erosion rounds",
            Frontier::ClosestDissimilar { erosion_rounds: 2 },
        ),
        (
            "SVM support vectors (σ = 1)",
            Frontier::SupportVectors {
                svm: SvmParams::default(),
            },
        ),
    ] {
        step(label);
        let spec = ClassifierSpec::Classomatic(ClassomaticParams {
            frontier,
            ..best.clone()
        });
        let r = run("Classomatic", spec, &train1, &test1)?;
        let points = match &r.model.trained {
            Trained::Classomatic(m) => m.frontier_size(),
            _ => 0,
        };
        let _ = writeln!(
            frontier_rows,
            "| {label} | {points} | {:.2} |",
            100.0 * r.report.correct_rate
        );
        if classomatic_main.is_none() {
            classomatic_main = Some(r);
        }
    }
    let _ = writeln!(
        md,
        "## Classomatic frontier detection (§4.3)\n\n{frontier_rows}"
    );
    step("svm σ=1");
    let svm1 = run(
        "SVM σ=1",
        ClassifierSpec::Svm(SvmParams::default()),
        &train1,
        &test1,
    )?;
    step("svm scaled");
    let svm2 = run(
        "SVM scaled σ",
        ClassifierSpec::Svm(SvmParams {
            scaled: true,
            ..SvmParams::default()
        }),
        &train1,
        &test1,
    )?;
    bar.finish_and_clear();
    if let Some(cm) = &classomatic_main {
        let _ = writeln!(
            md,
            "## Table 5.7: Classomatic against the SVM baseline\n\n{}",
            side_by_side(&[cm, &svm1, &svm2])
        );
    }
    let _ = writeln!(
        md,
        "## Single-label mode of the RBF networks (best score wins, §3.3)\n"
    );
    let _ = writeln!(md, "| classifier | correct (%) |\n|---|---:|");
    for r in [&conv1, &conv2, &novel1, &novel2] {
        if let Some(s) = &r.single {
            let _ = writeln!(md, "| {} | {:.2} |", r.label, 100.0 * s.correct_rate);
        }
    }
    print!("{md}");
    if let Some(out) = &a.out {
        // The real-data table `bench/tabular.sh` keeps in the same file (between its
        // markers) stays.
        let kept = std::fs::read_to_string(out)
            .ok()
            .and_then(|old| old.find(TABULAR_MARK).map(|i| old[i..].to_owned()));
        if let Some(block) = kept {
            md.push('\n');
            md.push_str(&block);
        }
        std::fs::write(out, &md).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}

/// Where `bench/tabular.sh`'s section of `docs/results.md` starts.
const TABULAR_MARK: &str = "<!-- tabular -->";

#[derive(Debug, Args)]
pub struct BenchClassifyArgs {
    /// Training data (CSV or database folder: `train.csv`).
    #[arg(long = "train", value_name = "CSV|DIR", default_value = "data/sim-db")]
    train: PathBuf,
    /// Test data (CSV or database folder: `test.csv`).
    #[arg(long = "test", value_name = "CSV|DIR", default_value = "data/sim-db")]
    test: PathBuf,
    /// Timed passes over the test set per classifier (the median pass is reported).
    #[arg(long, default_value_t = 200)]
    passes: usize,
    /// Training objects for the split-and-merge training time (the thesis: 561).
    #[arg(long, default_value_t = 561)]
    train_objects: usize,
    /// Print JSON (`{"tool", "predict": [{"classifier", "ns_per_object"}], "train_split_merge_ms"}`).
    #[arg(long)]
    json: bool,
}

/// Median of `samples` (sorted in place).
fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples.get(samples.len() / 2).copied().unwrap_or(f64::NAN)
}

pub fn bench_classify(a: BenchClassifyArgs) -> Result<()> {
    let train = load(&a.train, "train.csv")?.up_to_level(1);
    let test = load(&a.test, "test.csv")?
        .with_classes(&train.classes)?
        .select(&train.feature_names)?;
    let sets = FeatureSets::default_for(train.dim);
    let specs = [
        ("rbf σ×2.1", ClassifierSpec::Rbf(RbfParams::default())),
        (
            "rbf σ×8",
            ClassifierSpec::Rbf(RbfParams {
                sigma_coefficient: 8.0,
                ..RbfParams::default()
            }),
        ),
        (
            "rbf-split-merge k=4.5",
            ClassifierSpec::RbfSplitMerge(SplitMergeParams {
                preset: cartomatic_classify::Preset::Thesis,
                ..SplitMergeParams::default()
            }),
        ),
        (
            "classomatic",
            ClassifierSpec::Classomatic(ClassomaticParams::default()),
        ),
        (
            "svm σ=1",
            ClassifierSpec::Svm(SvmParams {
                preset: cartomatic_classify::Preset::Thesis,
                ..SvmParams::default()
            }),
        ),
    ];
    let mut rows = Vec::new();
    for (label, spec) in specs {
        let model = Model::train(&train, &spec, &sets, 0, 0, |_, _| {})?;
        let mut passes = Vec::with_capacity(a.passes);
        let mut sink = 0.0;
        for _ in 0..a.passes.max(1) {
            let t = std::time::Instant::now();
            for i in 0..test.len() {
                let p = model.predict(test.row(i))?;
                sink += p.scores.first().copied().unwrap_or(0.0);
            }
            passes.push(t.elapsed().as_secs_f64() * 1e9 / test.len().max(1) as f64);
        }
        std::hint::black_box(sink);
        rows.push((label, median(&mut passes)));
    }
    // Split-and-merge training on the first `train_objects` objects (normalised once).
    let n = a.train_objects.min(train.len());
    let mut part = train.clone();
    part.x.truncate(n * train.dim);
    part.y.truncate(n);
    let part = cartomatic_classify::Normaliser::fit(&part).apply(&part);
    let mut times = Vec::new();
    for _ in 0..20 {
        let t = std::time::Instant::now();
        std::hint::black_box(
            cartomatic_classify::split_merge::SplitMergeClassifier::train(
                &part,
                &sets,
                &SplitMergeParams::default(),
            )?,
        );
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let train_ms = median(&mut times);
    if a.json {
        let predict: Vec<_> = rows
            .iter()
            .map(|(c, ns)| serde_json::json!({"classifier": c, "ns_per_object": ns}))
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "tool": "cartomatic",
                "test_objects": test.len(),
                "predict": predict,
                "train_split_merge_objects": n,
                "train_split_merge_ms": train_ms,
            })
        );
    } else {
        println!(
            "prediction per object ({} test objects, median of {} passes):",
            test.len(),
            a.passes
        );
        for (c, ns) in &rows {
            println!("  {c:24} {:>9.3} µs", ns / 1e3);
        }
        println!("split-and-merge training on {n} objects: {train_ms:.3} ms");
    }
    Ok(())
}
