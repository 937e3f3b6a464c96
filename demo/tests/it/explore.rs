//! The exploration model (`cartomatic_demo::explore`): robots that follow the server's explore
//! targets find the arena's objects sooner than robots on their planned paths, on the seeds and
//! arena of `cartomatic-active` (3 robots, 30 objects).

use cartomatic_demo::demo::simulation;
use cartomatic_demo::explore::run;

#[test]
fn robots_that_follow_the_explore_targets_find_the_objects_sooner() {
    let duration = 90.0;
    let (mut passive, mut active) = (Vec::new(), Vec::new());
    for seed in [23, 24, 25, 26, 27] {
        let p = run(simulation(seed, 3, 30), duration, false);
        let a = run(simulation(seed, 3, 30), duration, true);
        let time = |r: &cartomatic_demo::explore::ModelRun| r.time_to(0.95).unwrap_or(duration);
        eprintln!(
            "seed {seed}: passive {:.1} s ({} found, {:.0} % seen), active {:.1} s ({} found, \
             {:.0} % seen, {} goals)",
            time(&p),
            p.found_at.iter().flatten().count(),
            100.0 * p.seen_share,
            time(&a),
            a.found_at.iter().flatten().count(),
            100.0 * a.seen_share,
            a.goals
        );
        assert_eq!(p.goals, 0);
        assert!(a.goals > 0);
        // The active fleet sees the whole arena.
        assert!(a.seen_share > 0.95, "seed {seed}: {:.2} seen", a.seen_share);
        assert!(a.found_at.iter().flatten().count() >= 29, "seed {seed}");
        passive.push(time(&p));
        active.push(time(&a));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (p, a) = (mean(&passive), mean(&active));
    eprintln!("time to 95 % found: passive {p:.1} s, active {a:.1} s");
    assert!(a < 0.6 * p, "active {a:.1} s against passive {p:.1} s");
    // Deterministic: the same seed runs the same.
    assert_eq!(
        run(simulation(24, 3, 30), 30.0, true),
        run(simulation(24, 3, 30), 30.0, true)
    );
}

/// The same on 60 arenas (seeds 23-82), to tell designs apart: one seed's time moves by
/// ±15 s with a small change, so five seeds cannot. About a minute; run with
/// `cargo nextest run -p cartomatic-demo explore --run-ignored only --no-capture`.
#[test]
#[ignore = "a minute of runs, for comparing designs"]
fn on_sixty_arenas_the_active_fleet_finds_the_objects_sooner() {
    let duration = 90.0;
    let mean = |active: bool| {
        let t: Vec<f64> = (23..83)
            .map(|seed| {
                run(simulation(seed, 3, 30), duration, active)
                    .time_to(0.95)
                    .unwrap_or(duration)
            })
            .collect();
        t.iter().sum::<f64>() / t.len() as f64
    };
    let (p, a) = (mean(false), mean(true));
    eprintln!(
        "60 arenas, time to 95 % found: passive {p:.1} s, active {a:.1} s (×{:.2})",
        a / p
    );
    assert!(a < 0.6 * p, "active {a:.1} s against passive {p:.1} s");
}

/// The hard arena (`SimConfig::hard`: 60 objects, 3 robots) is why its runs last 45 s: the
/// active fleet brings at least 90 % of the objects into view within 45 s on every seed of
/// the demo's figures, which it does not within 30 s (44–56 of 60 there: a run that short
/// measures the exploration, not the recognition).
#[test]
fn in_the_hard_arena_the_active_fleet_sees_nine_tenths_of_the_objects_in_45_s() {
    use cartomatic_sim::{SimConfig, Simulation};
    for seed in [23, 24, 25, 26, 27] {
        let found = |d: f64| {
            run(Simulation::new(seed, &SimConfig::hard(3)), d, true)
                .found_at
                .iter()
                .flatten()
                .count()
        };
        let (short, long) = (found(30.0), found(45.0));
        eprintln!("seed {seed}: {short} of 60 in view within 30 s, {long} within 45 s");
        assert!(long >= 54, "seed {seed}: {long} of 60 within 45 s");
    }
}

/// The hard arena (`SimConfig::hard`) on 60 arenas (seeds 23-82) over 45 s, to tell designs
/// apart where the short runs and the touching clusters make the exploration the limit: objects
/// brought into view, active against passive, and the arenas where the active fleet sees fewer
/// than 90 % of them (seed 45: 33 of its 60 objects stand behind a wall with two doors). About
/// a minute; run with `cargo nextest run -p cartomatic-demo explore --run-ignored only
/// --no-capture`.
#[test]
#[ignore = "a minute of runs, for comparing designs"]
fn on_sixty_hard_arenas_the_active_fleet_sees_more_of_the_objects() {
    use cartomatic_sim::{SimConfig, Simulation};
    let (mut passive, mut active, mut short) = (0, 0, Vec::new());
    for seed in 23..83 {
        let found = |on: bool| {
            run(Simulation::new(seed, &SimConfig::hard(3)), 45.0, on)
                .found_at
                .iter()
                .flatten()
                .count()
        };
        let (p, a) = (found(false), found(true));
        passive += p;
        active += a;
        if a < 54 {
            short.push(seed);
        }
    }
    eprintln!(
        "60 hard arenas, objects in view within 45 s: passive {passive}, active {active} of 3600; \
         active under 90 % on {} arenas: {short:?}",
        short.len()
    );
    assert!(
        active > passive,
        "active {active} against passive {passive}"
    );
}
