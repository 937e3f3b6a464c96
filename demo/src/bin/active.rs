//! `cartomatic-active`: active against passive exploration (issue #19, item 3), on the same
//! seeds and durations. Each run is a real demo (the server and the simulated robots in one
//! process, real Zenoh and HTTP on loopback, in real time); the active runs' robots follow the
//! server's look requests (`--active`), the passive runs' wander on their planned paths.
//!
//! It reports, per seed and mode, the time until 95 % of the true objects are resolved with
//! their right class, the fused accuracy at 30 s and at the end, and the mean; it writes the
//! Markdown table into a results file between `<!-- active -->` markers and an SVG plot of the
//! share of objects resolved right over time, the mean of each mode.
//!
//!     cargo run --release -p cartomatic-demo --bin cartomatic-active -- \
//!         --repeats 2 --results docs/results.md --plot docs/active-vs-passive.svg

use anyhow::{Context, Result};
use cartomatic_demo::demo::{self, DemoOptions, DemoReport, Progress};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;

/// Active against passive exploration on the same seeds (issue #19, item 3).
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// Arena seeds.
    #[arg(long, value_delimiter = ',', default_value = "23,24,25,26,27")]
    seeds: Vec<u64>,
    /// Robots.
    #[arg(long, default_value_t = 3)]
    robots: usize,
    /// Objects in the arena.
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Length of each run (s, real time).
    #[arg(long, default_value_t = 90.0)]
    duration: f64,
    /// Write the table into this Markdown file between its `<!-- active -->` markers.
    #[arg(long, value_name = "FILE")]
    results: Option<PathBuf>,
    /// Write the SVG plot here.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Active runs per seed. A passive run repeats to the second and runs once; an active
    /// run does not (the robots choose from the server's once-a-second requests in real
    /// time, and one different choice changes the rest of the run), and the mean over
    /// repeats is what tells two builds apart.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    repeats: u32,
    /// Run on a simulated clock (`cartomatic-demo --lockstep`): every run repeats exactly,
    /// active ones too, so one run per seed and mode tells two builds apart; times are
    /// simulated seconds.
    #[arg(long)]
    lockstep: bool,
    /// Folder of the runs' logs (a temporary one by default).
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
}

struct Run {
    seed: u64,
    active: bool,
    repeat: u32,
    report: DemoReport,
}

/// The accuracy of objects seen 3 times or more at `t` s (the last sample before).
fn accuracy_at(series: &[Progress], t: f64) -> f64 {
    series
        .iter()
        .take_while(|p| p.t_s <= t)
        .last()
        .map_or(0.0, |p| p.fused_accuracy)
}

fn fmt_time(t: Option<f64>) -> String {
    t.map_or("not reached".into(), |t| format!("{t:.0} s"))
}

fn table(runs: &[Run], a: &Args) -> String {
    let mut t = format!(
        "{} robots, {} objects, {} s per run, {}, {} active run(s) per seed. Time: until 95 % of the true objects are resolved with their right class.\n\n\
         | seed | mode | time to 95 % right | fused accuracy at 30 s | at the end | right at the end | look goals |\n\
         |---|---|---|---|---|---|---|\n",
        a.robots,
        a.objects,
        a.duration,
        if a.lockstep {
            "simulated time (`cartomatic-active --lockstep`: every run repeats exactly)"
        } else {
            "real time (`cartomatic-active`)"
        },
        a.repeats
    );
    for r in runs {
        let p = &r.report;
        t.push_str(&format!(
            "| {} | {} | {} | {:.1} % | {:.1} % | {} / {} | {} |\n",
            r.seed,
            match (r.active, a.repeats) {
                (false, _) => "passive".to_string(),
                (true, 1) => "active".to_string(),
                (true, _) => format!("active, run {}", r.repeat + 1),
            },
            fmt_time(p.time_to_95_right_s),
            100.0 * accuracy_at(&p.series, 30.0),
            100.0 * p.score.accuracy(),
            p.score.truth_right,
            p.score.truth,
            p.look_goals,
        ));
    }
    for active in [false, true] {
        let of: Vec<&Run> = runs.iter().filter(|r| r.active == active).collect();
        let n = of.len().max(1) as f64;
        let times: Vec<f64> = of
            .iter()
            .map(|r| r.report.time_to_95_right_s.unwrap_or(a.duration))
            .collect();
        t.push_str(&format!(
            "| **mean** | **{}** | **{:.0} s**{} | **{:.1} %** | **{:.1} %** | | |\n",
            if active { "active" } else { "passive" },
            times.iter().sum::<f64>() / n,
            if of.iter().any(|r| r.report.time_to_95_right_s.is_none()) {
                " (not reached counted as the run's length)"
            } else {
                ""
            },
            100.0
                * of.iter()
                    .map(|r| accuracy_at(&r.report.series, 30.0))
                    .sum::<f64>()
                / n,
            100.0 * of.iter().map(|r| r.report.score.accuracy()).sum::<f64>() / n,
        ));
    }
    if a.repeats > 1 {
        let means: Vec<String> = (0..a.repeats)
            .map(|k| {
                let of: Vec<f64> = runs
                    .iter()
                    .filter(|r| r.active && r.repeat == k)
                    .map(|r| r.report.time_to_95_right_s.unwrap_or(a.duration))
                    .collect();
                format!("{:.0} s", of.iter().sum::<f64>() / of.len().max(1) as f64)
            })
            .collect();
        t.push_str(&format!(
            "\nThe active mean of each run over the seeds: {}.\n",
            means.join(" / ")
        ));
    }
    t
}

/// The mean share of true objects resolved right, second by second, of `runs`.
fn mean_curve(runs: &[&Run], duration: f64) -> Vec<(f64, f64)> {
    (0..=duration.ceil() as usize)
        .map(|s| {
            let t = s as f64;
            let sum: f64 = runs
                .iter()
                .map(|r| {
                    let p = r.report.series.iter().take_while(|p| p.t_s <= t).last();
                    p.map_or(0.0, |p| p.right as f64 / r.report.score.truth.max(1) as f64)
                })
                .sum();
            (t, 100.0 * sum / runs.len().max(1) as f64)
        })
        .collect()
}

fn main() -> Result<()> {
    let a = Args::parse();
    cartomatic_zenoh::logging::init(cartomatic_zenoh::logging::LogFormat::default(), "warn");
    let logs = a.log_dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("cartomatic-active-{}", std::process::id()))
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let mut runs = Vec::new();
    for &seed in &a.seeds {
        let modes = std::iter::once((false, 0)).chain((0..a.repeats).map(|k| (true, k)));
        for (active, repeat) in modes {
            eprintln!(
                "cartomatic-active: seed {seed}, {}, {} s…",
                if active { "active" } else { "passive" },
                a.duration
            );
            let opts = DemoOptions {
                robots: a.robots,
                objects: a.objects,
                seed,
                duration_s: a.duration,
                http: "127.0.0.1:0".into(),
                log_dir: logs.join(format!("{seed}-{active}-{repeat}")),
                active,
                lockstep: a.lockstep,
                progress_every: None,
                ..DemoOptions::default()
            };
            let report = rt.block_on(async {
                let d = demo::start(opts).await?;
                d.finish(Duration::from_secs(10)).await
            })?;
            eprintln!(
                "  time to 95 % right {}, fused accuracy {:.1} %, {} look goals{}",
                fmt_time(report.time_to_95_right_s),
                100.0 * report.score.accuracy(),
                report.look_goals,
                match report.lockstep_timeouts {
                    Some(n) if n > 0 => format!(", {n} lockstep waits ran out (may not repeat)"),
                    _ => String::new(),
                }
            );
            runs.push(Run {
                seed,
                active,
                repeat,
                report,
            });
        }
    }
    let t = table(&runs, &a);
    println!("{t}");
    if let Some(path) = &a.results {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let (start, end) = ("<!-- active -->", "<!-- /active -->");
        let (Some(i), Some(j)) = (text.find(start), text.find(end)) else {
            anyhow::bail!("{} has no {start} … {end} markers", path.display());
        };
        let out = format!("{}{start}\n{t}{}", &text[..i], &text[j..]);
        std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &a.plot {
        let passive: Vec<&Run> = runs.iter().filter(|r| !r.active).collect();
        let active: Vec<&Run> = runs.iter().filter(|r| r.active).collect();
        let title = format!(
            "{} robots, {} objects, mean of {} seeds ({} active run(s) each)",
            a.robots,
            a.objects,
            a.seeds.len(),
            a.repeats
        );
        let svg = demo::plot_curves_svg(
            &[
                (
                    "passive: true objects resolved right",
                    mean_curve(&passive, a.duration),
                ),
                (
                    "active: true objects resolved right",
                    mean_curve(&active, a.duration),
                ),
            ],
            &title,
        )?;
        std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))?;
    }
    std::fs::remove_dir_all(&logs).ok();
    Ok(())
}
