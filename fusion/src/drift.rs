//! Each robot's localisation drift, estimated from what the other robots see (issue #19,
//! item 2). Pure.
//!
//! A SLAM's pose drifts slowly: for seconds at a time a robot reports itself some centimetres
//! and a degree or two off, and every object it sees lands off by as much (plus the heading's
//! lever arm). Two robots drifting apart put one object in two places, which the association
//! takes for two objects. But the objects themselves do not move: when robot A sees an object
//! that other robots have seen, the difference between where A puts it and where the others
//! do measures A's drift relative to theirs.
//!
//! The drift of a robot is the state `θ = (δx, δy, δψ)`: its reported pose minus its true one.
//! An object seen at `p` from the reported position `o` really is at about
//! `p − H θ`, `H = [[1, 0, −(p − o)ᵧ], [0, 1, (p − o)ₓ]]` (a small rotation about the robot).
//! Each robot's `θ` is a Kalman filter over an Ornstein–Uhlenbeck process: mean 0, stationary
//! standard deviations `position_sigma_m` and `heading_sigma_deg`, correlation time
//! `correlation_s`, advanced by the robot's own stamps. An observation associated with a track
//! that other robots have seen is a measurement of `H θ` with the track's position from those
//! robots alone as reference (innovation covariance `H P Hᵀ + R + P_ref`, gated at χ²₂ 99 %).
//!
//! Every observation is corrected by its robot's current estimate before association, and its
//! covariance grows by `H P Hᵀ`: an uncertain correction widens the gate (views of one object
//! from robots that have not been compared yet still join) and weighs less in the fused
//! position. Only relative drift is observable; the prior's pull to 0 puts the fleet's mean
//! drift at zero, so the fused map sits where the robots' average pose says.
//!
//! This is our addition: the thesis's robots localise with a LIDAR and are never corrected
//! (§5.1, the MiniRex robots); the drift (σ 0.15 m, 3°) is a SLAM's.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The `[association.drift]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriftConfig {
    /// Estimate and correct each robot's drift.
    pub enabled: bool,
    /// Stationary standard deviation of the drift of a robot's position, per axis (m).
    pub position_sigma_m: f64,
    /// Stationary standard deviation of the drift of its heading (deg). A camera of 57° sees
    /// its objects ahead, where a heading drift and a sideways one move them alike: over a
    /// short run the filter cannot tell the two apart, and a prior that lets the heading take
    /// the blame turns the translation wrong when the robot turns. 0.3° (the drift taken as a
    /// translation) against the true 3° of the hard arena: duplicates 11 → 8, accuracy up on
    /// three seeds of five (`cartomatic-demo --hard`, seeds 23–27).
    pub heading_sigma_deg: f64,
    /// Correlation time of the drift (s): how long an estimate stays good without a new
    /// measurement. A SLAM's drift varies over tens of seconds (the hard arena's: sinusoids of
    /// 40 to 90 s periods).
    pub correlation_s: f64,
    /// Innovation gate (χ²₂; 99 % = 9.21): a larger innovation is an association mistake,
    /// not drift, and is not used.
    pub gate_chi2: f64,
    /// Error of one measurement beyond the observations' covariances (m, per axis): where a
    /// robot puts an object also depends on the side it sees, the same way frame after frame,
    /// so views of one object are not independent measurements.
    pub measurement_sigma_m: f64,
    /// One robot's views of one track measure its drift at most this often (s): consecutive
    /// frames of one object repeat one measurement.
    pub interval_s: f64,
}

impl Default for DriftConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            position_sigma_m: 0.15,
            heading_sigma_deg: 0.3,
            correlation_s: 20.0,
            gate_chi2: 9.21,
            measurement_sigma_m: 0.08,
            interval_s: 1.0,
        }
    }
}

impl DriftConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), crate::ConfigError> {
        for (name, v) in [
            ("position_sigma_m", self.position_sigma_m),
            ("heading_sigma_deg", self.heading_sigma_deg),
            ("correlation_s", self.correlation_s),
            ("gate_chi2", self.gate_chi2),
            ("measurement_sigma_m", self.measurement_sigma_m),
            ("interval_s", self.interval_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(crate::ConfigError::new(
                    format!("association.drift.{name}"),
                    v,
                    "must be > 0",
                ));
            }
        }
        Ok(())
    }

    fn stationary(&self) -> Matrix3<f64> {
        let s = self.position_sigma_m.powi(2);
        Matrix3::from_diagonal(&Vector3::new(
            s,
            s,
            self.heading_sigma_deg.to_radians().powi(2),
        ))
    }
}

/// One robot's drift estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Drift {
    /// `(δx, δy, δψ)`: m, m, rad.
    pub mean: Vector3<f64>,
    /// Its covariance.
    pub cov: Matrix3<f64>,
    /// The stamp it is at (ns).
    pub stamp_ns: u64,
    /// Measurements used.
    pub updates: u64,
    /// Measurements refused by the gate.
    pub refused: u64,
}

/// The lever of a drift on an object seen at `p` from `o` (floor plane): `H`.
fn lever(p: Vector2<f64>, o: Vector2<f64>) -> Matrix2x3<f64> {
    let v = p - o;
    Matrix2x3::new(1.0, 0.0, -v.y, 0.0, 1.0, v.x)
}

impl Drift {
    /// The prior: no drift, the stationary uncertainty.
    pub fn new(cfg: &DriftConfig, stamp_ns: u64) -> Self {
        Self {
            mean: Vector3::zeros(),
            cov: cfg.stationary(),
            stamp_ns,
            updates: 0,
            refused: 0,
        }
    }

    /// Advances the process to `stamp_ns` (never backwards: an older stamp changes nothing).
    pub fn predict(&mut self, cfg: &DriftConfig, stamp_ns: u64) {
        if stamp_ns <= self.stamp_ns {
            return;
        }
        let dt = (stamp_ns - self.stamp_ns) as f64 * 1e-9;
        let a = (-dt / cfg.correlation_s).exp();
        self.mean *= a;
        self.cov = self.cov * (a * a) + cfg.stationary() * (1.0 - a * a);
        self.stamp_ns = stamp_ns;
    }

    /// The correction of an object seen at `p` from `o`: the position to use and the
    /// covariance to add (floor plane).
    pub fn correct(&self, p: Vector2<f64>, o: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let h = lever(p, o);
        (p - h * self.mean, h * self.cov * h.transpose())
    }

    /// A measurement: the robot saw at `p` (uncorrected, covariance `r`, from `o`) an object
    /// the other robots put at `reference` (covariance `reference_cov`). Returns whether it
    /// passed the gate and was used.
    pub fn update(
        &mut self,
        cfg: &DriftConfig,
        p: Vector2<f64>,
        o: Vector2<f64>,
        r: &Matrix2<f64>,
        reference: Vector2<f64>,
        reference_cov: &Matrix2<f64>,
    ) -> bool {
        let h = lever(p, o);
        let y = p - reference - h * self.mean;
        let noise = r + reference_cov + Matrix2::identity() * cfg.measurement_sigma_m.powi(2);
        let s = h * self.cov * h.transpose() + noise;
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        if (y.transpose() * s_inv * y)[(0, 0)] > cfg.gate_chi2 {
            self.refused += 1;
            return false;
        }
        let k = self.cov * h.transpose() * s_inv;
        self.mean += k * y;
        // Joseph form: stays symmetric positive semi-definite.
        let i_kh = Matrix3::identity() - k * h;
        self.cov = i_kh * self.cov * i_kh.transpose() + k * noise * k.transpose();
        self.updates += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> DriftConfig {
        DriftConfig {
            enabled: true,
            heading_sigma_deg: 3.0,
            ..DriftConfig::default()
        }
    }

    #[test]
    fn repeated_offsets_are_learnt_and_corrected() {
        // The robot at the origin reports objects 0.2 m east of where the others put them, all
        // around it: a pure translation.
        let c = cfg();
        let mut d = Drift::new(&c, 0);
        let r = Matrix2::identity() * 0.03f64.powi(2);
        let o = Vector2::new(0.0, 0.0);
        for k in 0..40u64 {
            let a = k as f64 * 0.7;
            let truth = Vector2::new(2.0 * a.cos(), 2.0 * a.sin());
            d.predict(&c, k * 100_000_000);
            assert!(d.update(&c, truth + Vector2::new(0.2, 0.0), o, &r, truth, &r));
        }
        assert!((d.mean.x - 0.2).abs() < 0.03, "{:?}", d.mean);
        assert!(
            d.mean.y.abs() < 0.03 && d.mean.z.abs() < 0.01,
            "{:?}",
            d.mean
        );
        let (p, _) = d.correct(Vector2::new(1.2, 1.0), o);
        assert!((p - Vector2::new(1.0, 1.0)).norm() < 0.04, "{p:?}");
    }

    #[test]
    fn a_heading_drift_is_told_from_a_translation() {
        // 3° of heading: objects 2 m ahead land 0.105 m to the left, objects behind to the right.
        let c = cfg();
        let mut d = Drift::new(&c, 0);
        let r = Matrix2::identity() * 0.02f64.powi(2);
        let o = Vector2::new(1.0, 1.0);
        let psi = 3f64.to_radians();
        for k in 0..60u64 {
            let a = k as f64 * 1.3;
            let v = Vector2::new(2.0 * a.cos(), 2.0 * a.sin());
            let seen = o + nalgebra::Rotation2::new(psi) * v;
            d.predict(&c, k * 50_000_000);
            d.update(&c, seen, o, &r, o + v, &r);
        }
        assert!((d.mean.z - psi).abs() < 0.5f64.to_radians(), "{:?}", d.mean);
        assert!(d.mean.xy().norm() < 0.03, "{:?}", d.mean);
    }

    #[test]
    fn without_measurements_the_estimate_returns_to_the_prior() {
        let c = cfg();
        let mut d = Drift::new(&c, 0);
        d.mean = Vector3::new(0.2, -0.1, 0.02);
        d.cov = Matrix3::identity() * 1e-4;
        d.predict(&c, 300_000_000_000); // 300 s = 15 correlation times
        assert!(d.mean.norm() < 1e-4);
        assert!((d.cov - c.stationary()).norm() < 1e-6);
        // Time does not run backwards.
        let before = d.clone();
        d.predict(&c, 5);
        assert_eq!(d, before);
    }

    #[test]
    fn an_association_mistake_is_refused() {
        let c = cfg();
        let mut d = Drift::new(&c, 0);
        let r = Matrix2::identity() * 0.02f64.powi(2);
        let p = Vector2::new(2.0, 0.0);
        assert!(!d.update(&c, p, Vector2::zeros(), &r, p + Vector2::new(1.5, 0.0), &r));
        assert_eq!((d.updates, d.refused), (0, 1));
        assert_eq!(d.mean, Vector3::zeros());
    }
}
