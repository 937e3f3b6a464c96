//! Issue #19, item 2: the harder arena. Sixty objects fit, most of them in touching clusters,
//! and the reported poses drift like a SLAM's: σ 0.15 m per axis and 3° in heading, slowly.

use cartomatic_sim::{SimConfig, Simulation};

#[test]
fn the_hard_arena_has_touching_clusters_and_a_slam_like_drift() {
    let sim = Simulation::new(23, &SimConfig::hard(3));
    assert_eq!(sim.robots.len(), 3);
    let objects = &sim.arena.objects;
    assert_eq!(objects.len(), 60);
    // Footprint gaps: most objects have a neighbour within 0.2 m of their footprint circle.
    let close = objects
        .iter()
        .enumerate()
        .filter(|(i, a)| {
            objects.iter().enumerate().any(|(j, b)| {
                let d = (a.xy[0] - b.xy[0]).hypot(a.xy[1] - b.xy[1]);
                *i != j && d - a.radius - b.radius <= 0.2
            })
        })
        .count();
    assert!(close >= 30, "{close} of 60 in clusters");
    // The drift over 600 s of one robot: σ per axis and in heading, and slow (1 s apart, the
    // error barely moves).
    let r = &sim.robots[0];
    let (mut ex, mut eh, mut step) = (Vec::new(), Vec::new(), 0.0f64);
    let mut last: Option<(f64, f64)> = None;
    for k in 0..6000 {
        let t = k as f32 * 0.1;
        let (p, q) = (r.pose_at(t), r.reported_pose_at(t));
        let (dx, dh) = (
            f64::from(q.x - p.x),
            f64::from(
                (q.yaw - p.yaw + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
                    - std::f32::consts::PI,
            ),
        );
        ex.push(dx);
        eh.push(dh);
        if k % 10 == 0 {
            if let Some((lx, _)) = last {
                step = step.max((dx - lx).abs());
            }
            last = Some((dx, dh));
        }
    }
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    };
    let (sx, sh) = (sd(&ex), sd(&eh).to_degrees());
    eprintln!("drift σ {sx:.3} m, {sh:.2}°; largest change in 1 s {step:.3} m");
    assert!((0.08..=0.25).contains(&sx), "σ x {sx}");
    assert!((1.5..=5.0).contains(&sh), "σ heading {sh}°");
    // Slowly varying, not white: within a second it moves by a fraction of σ (plus the 2 cm
    // white noise, twice).
    assert!(step < 0.1 + 4.0 * 0.02, "{step}");
}
