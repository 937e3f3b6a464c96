//! Issue #19, item 5: a real demo run (the server and two simulated robots in one process)
//! records its state every second, and its report's series draws as an SVG plot; its final
//! map can be written out (`--map-out`).

use cartomatic_demo::demo::{self, DemoOptions};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_demo_run_records_its_accuracy_every_second_and_plots_it() {
    let (opts, dir) = crate::small_demo("timeline", 4.0);
    let map = dir.join("map.json");
    let opts = DemoOptions {
        map_out: Some(map.clone()),
        ..opts
    };
    let d = demo::start(opts).await.unwrap();
    let report = d.finish(Duration::from_secs(10)).await.unwrap();
    // `--map-out`: the final map, the objects the report scored.
    let objects: Vec<cartomatic_proto::FusedObject> =
        serde_json::from_slice(&std::fs::read(&map).unwrap()).unwrap();
    assert_eq!(objects.len(), report.score.objects);
    let confirmed = objects
        .iter()
        .filter(|o| o.status != cartomatic_proto::ObjectStatus::Tentative)
        .count();
    assert_eq!(confirmed, report.score.confirmed);
    let s = &report.series;
    // A sample at the start, one a second, one at the end.
    assert!(s.len() >= 4, "{} samples", s.len());
    assert!(s.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    assert_eq!(s[0].resolved, 0);
    let last = s.last().unwrap();
    // The last sample is the final map's.
    assert_eq!(last.found, report.score.truth_found);
    assert_eq!(last.eligible, report.score.eligible);
    assert!((last.fused_accuracy - report.score.accuracy()).abs() < 1e-12);
    assert!((last.single_view_accuracy - report.single_view.accuracy()).abs() < 1e-12);
    assert!(last.right <= last.resolved && last.resolved <= report.score.objects);
    let svg = demo::plot_svg(s, report.score.truth, "test run").unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..60.min(svg.len())]);
    // One line per curve (a polyline each) and the legend's labels.
    assert!(svg.matches("<polyline").count() >= 3, "{svg}");
    assert!(svg.contains("single-view accuracy"));
    assert!(svg.contains("fused accuracy"));
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue #19, item 3, end to end: robots run with `active` follow the server's look requests
/// (here the explore targets of the arena nobody has seen yet, and the objects seen once):
/// they take goals and still build the map.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn active_robots_take_the_servers_look_requests_as_goals() {
    let (opts, dir) = crate::small_demo("active", 30.0);
    let opts = DemoOptions {
        unpaced: true,
        active: true,
        ..opts
    };
    let d = demo::start(opts).await.unwrap();
    let report = d.finish(Duration::from_secs(10)).await.unwrap();
    assert!(report.look_goals >= 2, "{} goals", report.look_goals);
    assert!(report.score.truth_found >= 1, "{:?}", report.score);
    assert!(report.observations_fused > 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue #19, item 3: on the simulated clock (`lockstep`), an active run (robots choosing
/// from the server's look requests, over real Zenoh sessions) repeats exactly: the same
/// samples, goals and observations, second by second on simulated time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lockstep_active_run_repeats_exactly() {
    let (base, dir) = crate::small_demo("lockstep", 15.0);
    let run = |n: usize| {
        let opts = DemoOptions {
            log_dir: dir.join(format!("logs-{n}")),
            active: true,
            lockstep: true,
            ..base.clone()
        };
        async move {
            let d = demo::start(opts).await.unwrap();
            d.finish(Duration::from_secs(10)).await.unwrap()
        }
    };
    let (a, b) = (run(1).await, run(2).await);
    for r in [&a, &b] {
        assert_eq!(r.lockstep_timeouts, Some(0));
        assert_eq!(r.frames_dropped, 0);
        assert_eq!(r.frames_processed, 2 * 75);
        // A sample each simulated second, 0 to 15.
        let t: Vec<f64> = r.series.iter().map(|p| p.t_s).collect();
        assert_eq!(t, (0..=15).map(f64::from).collect::<Vec<_>>());
        assert!(r.look_goals >= 2, "{} goals", r.look_goals);
    }
    let trace = |r: &demo::DemoReport| {
        let s: Vec<_> = r
            .series
            .iter()
            .map(|p| (p.found, p.resolved, p.right))
            .collect();
        (s, r.look_goals, r.observations_published, r.score.clone())
    };
    assert_eq!(trace(&a), trace(&b));
    std::fs::remove_dir_all(&dir).ok();
}
