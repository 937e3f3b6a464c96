//! Issue #16, scenario 1: a position covariance that is not positive semi-definite. The check
//! looked at the diagonal and the 2×2 minors only, so a 3×3 matrix with a negative determinant
//! passed; and the track update inverted whatever it got, so a handful of such observations
//! beside a well-seen object could throw it across the map.

use cartomatic_fusion::associate::information;
use cartomatic_fusion::validate::{Limits, Reason, observation};
use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::Observation;
use nalgebra::Matrix3;

const KEY: &str = "cartomatic/v1/robots/r3/observations";

/// Every 2×2 principal minor is positive (1 − 0.81) but the determinant is −2.89: an
/// eigenvalue of −0.8.
const INDEFINITE: [[f64; 3]; 3] = [[1.0, 0.9, 0.9], [0.9, 1.0, -0.9], [0.9, -0.9, 1.0]];

fn template() -> Observation {
    serde_json::from_str(include_str!("../../../data/observation.json")).unwrap()
}

#[test]
fn a_covariance_with_a_negative_determinant_is_refused() {
    let mut o = template();
    o.position_covariance = INDEFINITE;
    let bytes = serde_json::to_vec(&o).unwrap();
    let r = observation(KEY, &bytes, &Limits::default()).unwrap_err();
    assert_eq!(r.reason, Reason::BadCovariance);
    assert!(r.detail.contains("determinant"), "{}", r.detail);
    // Semi-definite (a singular matrix: a flat object seen edge-on) is still fine.
    o.position_covariance = [[0.01, 0.01, 0.0], [0.01, 0.01, 0.0], [0.0, 0.0, 0.01]];
    let bytes = serde_json::to_vec(&o).unwrap();
    assert!(observation(KEY, &bytes, &Limits::default()).is_ok());
}

#[test]
fn indefinite_observations_do_not_move_a_well_seen_object() {
    let mut world = World::new(CoreConfig::default());
    let base = template();
    let at = base.position;
    for frame in 0..20 {
        let mut o = base.clone();
        o.frame_seq = frame;
        world.ingest(&o);
    }
    // Five observations 0.2 m off with an indefinite covariance, fed to the core directly
    // (as a log replay does, without the wire's validation).
    for frame in 20..25 {
        let mut o = base.clone();
        o.frame_seq = frame;
        o.position = [at[0] + 0.2, at[1], at[2]];
        o.position_covariance = INDEFINITE.map(|r| r.map(|v| v * 0.01));
        world.ingest(&o);
    }
    let objects = world.objects(&Default::default());
    assert_eq!(objects.len(), 1, "{objects:?}");
    let p = objects[0].position;
    let moved = ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2)).sqrt();
    assert!(moved < 0.1, "moved {moved} m to {p:?}");
    let c = Matrix3::from_fn(|i, j| objects[0].position_covariance[i][j]);
    assert!(
        c.cholesky().is_some(),
        "covariance not positive definite: {c}"
    );
}

#[test]
fn information_falls_back_to_the_diagonal() {
    let r = Matrix3::from_fn(|i, j| INDEFINITE[i][j]);
    let info = information(&r, 0.0004);
    assert_eq!(info, Matrix3::identity());
    let pd = Matrix3::from_diagonal(&nalgebra::Vector3::new(4.0, 2.0, 1.0));
    assert!((information(&pd, 0.0004) * pd - Matrix3::identity()).norm() < 1e-12);
}
