//! Evidence fusion: a posterior over classes for each track from its observations' candidate
//! sets (issue #6; the thesis's §5.3 "crossing the information between robots").
//!
//! The thesis resolves an ambiguous candidate set by intersecting it with other robots' sets
//! for the same object. Made exact, that is Bayes' rule with the classifier's *likelihood of a
//! candidate set given the true class*, which the model's calibration table measures on
//! held-out data (`cartomatic_proto::model::Calibration`):
//!
//! - multi-label classifiers (the RBF networks, thesis Algorithm 1): the set `S` is scored by
//!   `P(S | t) = Π_c r_tc^[c∈S] (1 − r_tc)^[c∉S]`, with `r_tc = member_rate[t][c]`, the share
//!   of held-out objects of true class `t` whose set held `c`;
//!   times the order of the set, `P(best = b | t, S) = q_tb / Σ_{c∈S} q_tc` with
//!   `q_tc = best_rate[t][c]`: the held-out confusion restricted to the set's members. The
//!   set alone cannot tell two classes apart that it usually holds together (a black and a
//!   wheeled chair: both in 98 % of the sets of either in `cartomatic-demo`), while which of them
//!   scored best still does (89 % and 79 % right in the same run);
//! - single-label classifiers (Classomatic, SVM): `P(best = c | t) = best_rate[t][c]`, the
//!   held-out confusion matrix.
//!
//! Rates are Laplace-smoothed over the held-out counts, `(k + 1) / (n + 2)`, so no single
//! observation can rule a class out for ever. Observations are taken as independent given the
//! true class (the thesis's assumption when it crosses robots); the membership factorisation
//! treats classes as independent given the true class. Both are approximations: successive
//! frames of one robot share a viewpoint. [`FusionConfig::evidence_weight`] tempers every
//! observation's log-likelihood (1 = plain Bayes) for deployments that find the posterior
//! over-confident.
//!
//! **Views from nearer than the table measured** ([`FusionConfig::near_m`], 0.8 m: the
//! simulated training database's least viewing distance) are scored by their best class alone,
//! `P(best = b | t)`, as a single-label classifier's. There the camera sees part of the object,
//! and the sets are not the ones the table measured: of the views of a fan or a white box in
//! `cartomatic-active`'s five arenas whose set held both with "fan" on top, 80 % (264 of 328)
//! were of white boxes from 0.8 m or farther, as the table says, but 35 % (25 of 72) nearer.
//! Scored by their sets, a robot circling a fan at 0.55 m made it a white box for 46 s
//! (seed 25); scored by their best class, they make it a fan. Such a view also weighs
//! [`FusionConfig::near_weight`] (0.3) of a far one: its best class is right 73 % of the time
//! there, against 93–98 % from 0.8 to 4.4 m, and with a weight of 0.3 the table's odds for a
//! near fan-on-top view (0.857 against 0.115) become the 65 % fans measured above. A near view
//! with no member, or two members tied on top, is scored by its set, at the same weight. With
//! this, the five arenas take 30.2 s to 95 % right, against 32.6 s with near views scored by
//! their sets, and 39.6 s with near views left out altogether (the object then stays
//! unresolved until the fleet has explored the arena).
//!
//! **Fallback** when the observation's `model_id` is unknown to the server (no calibration
//! loaded): each candidate is a member with probability `fallback_hit_rate` (0.9) when it is
//! the true class and `fallback_false_rate` (0.2) otherwise: roughly the thesis's split-and-
//! merge networks (Table 5.6: CR 97 %, FP 41 % of sets with one wrong class among nine).
//!
//! The posterior is `softmax(Σ log P(S_i | t))` under a uniform prior. A track is `resolved`
//! when its best class reaches `resolve_confidence` (0.95) with at least `min_observations`
//! (2) observations.

use crate::classes::ClassList;
pub use crate::classes::ClassVector;
use cartomatic_proto::classes::MAX_CLASSES;
use cartomatic_proto::model::{Calibration, ModelInfo};
use cartomatic_proto::{ObjectStatus, Observation};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::Arc;

/// The `[fusion]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// Posterior probability at which a track is resolved.
    pub resolve_confidence: f64,
    /// Fewest observations of a resolved track.
    pub min_observations: u64,
    /// Fallback: probability that the true class is in the set.
    pub fallback_hit_rate: f64,
    /// Fallback: probability that a wrong class is in the set.
    pub fallback_false_rate: f64,
    /// Weight of each observation's log-likelihood (1 = Bayes; < 1 tempers correlated views).
    pub evidence_weight: f64,
    /// Model files (`robot-agent train` output) whose calibration tables the server uses.
    pub models: Vec<std::path::PathBuf>,
    /// Views from nearer than this (m, robot to object in the map plane) are scored by their
    /// best class alone; 0: never.
    pub near_m: f64,
    /// Weight of such a view's log-likelihood, times `evidence_weight`.
    pub near_weight: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self {
            resolve_confidence: 0.95,
            min_observations: 2,
            fallback_hit_rate: 0.9,
            fallback_false_rate: 0.2,
            evidence_weight: 1.0,
            models: Vec::new(),
            near_m: 0.8,
            near_weight: 0.3,
        }
    }
}

impl FusionConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), crate::ConfigError> {
        // In (0, 1), or (0, 1] for a weight.
        let unit = |name: &str, v: f64, one: bool| {
            if v > 0.0 && (v < 1.0 || (one && v == 1.0)) {
                Ok(())
            } else {
                Err(crate::ConfigError::new(
                    format!("fusion.{name}"),
                    v,
                    if one {
                        "must be in (0, 1]"
                    } else {
                        "must be in (0, 1)"
                    },
                ))
            }
        };
        unit("resolve_confidence", self.resolve_confidence, false)?;
        unit("fallback_hit_rate", self.fallback_hit_rate, false)?;
        unit("fallback_false_rate", self.fallback_false_rate, false)?;
        unit("evidence_weight", self.evidence_weight, true)?;
        unit("near_weight", self.near_weight, true)?;
        if !(self.near_m.is_finite() && self.near_m >= 0.0) {
            return Err(crate::ConfigError::new(
                "fusion.near_m",
                self.near_m,
                "must be a finite distance ≥ 0",
            ));
        }
        Ok(())
    }
}

/// Log-likelihood tables of one model over the server's class list (`n` classes, row-major
/// `n × n`: true class `t`, candidate `c` at `t * n + c`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelLikelihood {
    /// True for candidate-set classifiers.
    pub multi_label: bool,
    n: usize,
    /// `ln r_tc` and `ln (1 − r_tc)` for true class `t`, candidate `c`.
    member: Vec<(f64, f64)>,
    /// `ln P(best = c | t)`.
    best: Vec<f64>,
    /// `P(best = c | t)`: the set-order term sums these over the set's members.
    best_p: Vec<f64>,
}

impl ModelLikelihood {
    /// From a calibration table whose rows and columns follow `classes` (the model's class
    /// names), over the server's `list`. Classes of the list the model does not know get the
    /// fallback rates; classes of the model the list does not have are left out (the server
    /// refuses observations naming them).
    pub fn from_calibration(
        cal: &Calibration,
        classes: &[String],
        multi_label: bool,
        cfg: &FusionConfig,
        list: &ClassList,
    ) -> Result<Self, String> {
        let n = classes.len();
        cal.check(n)?;
        let ours: Vec<Option<usize>> = classes.iter().map(|c| list.index(c)).collect();
        let mut out = Self::fallback(cfg, list.len());
        out.multi_label = multi_label;
        let k = out.n;
        for (ti, t) in ours.iter().enumerate() {
            let Some(t) = *t else { continue };
            let items = cal.items[ti] as f64;
            // Laplace smoothing over the held-out counts.
            let smooth = |rate: f64, outcomes: f64| (rate * items + 1.0) / (items + outcomes);
            for (ci, c) in ours.iter().enumerate() {
                let Some(c) = *c else { continue };
                let r = smooth(cal.member_rate[ti][ci], 2.0);
                out.member[t * k + c] = (r.ln(), (1.0 - r).ln());
                out.best[t * k + c] = smooth(cal.best_rate[ti][ci], n as f64).ln();
            }
        }
        out.best_p = out.best.iter().map(|v| v.exp()).collect();
        Ok(out)
    }

    /// The fallback tables over `n` classes (see the module doc).
    pub fn fallback(cfg: &FusionConfig, n: usize) -> Self {
        let n = n.clamp(1, MAX_CLASSES);
        let (hit, fa) = (cfg.fallback_hit_rate, cfg.fallback_false_rate);
        let mut member = vec![(fa.ln(), (1.0 - fa).ln()); n * n];
        let wrong = if n > 1 {
            ((1.0 - hit) / (n - 1) as f64).ln()
        } else {
            f64::NEG_INFINITY
        };
        let mut best = vec![wrong; n * n];
        for t in 0..n {
            member[t * n + t] = (hit.ln(), (1.0 - hit).ln());
            best[t * n + t] = hit.ln();
        }
        Self {
            multi_label: true,
            n,
            member,
            best_p: best.iter().map(|v| v.exp()).collect(),
            best,
        }
    }

    /// `ln P(observation's candidates | t)` for every true class `t` of `list` (the list the
    /// tables were made for).
    pub fn log_likelihood(&self, obs: &Observation, list: &ClassList) -> ClassVector {
        self.log_likelihood_of(obs, list, false)
    }

    fn log_likelihood_of(&self, obs: &Observation, list: &ClassList, near: bool) -> ClassVector {
        let n = self.n;
        let mut is_member = [false; MAX_CLASSES];
        let mut best = None;
        // The set member with the top score, unless several share it (then no order).
        let mut top: Option<(usize, f64, bool)> = None;
        for c in &obs.candidates {
            let Some(k) = list.index(&c.class).filter(|&k| k < n) else {
                continue;
            };
            best.get_or_insert(k);
            if c.member {
                is_member[k] = true;
                top = match top {
                    Some((_, s, _)) if c.score > s => Some((k, c.score, false)),
                    Some((b, s, tied)) => Some((b, s, tied || c.score == s)),
                    None => Some((k, c.score, false)),
                };
            }
        }
        let mut out = ClassVector::zeros(n);
        // Scored by one class: a single-label classifier's best, or a near view's best member
        // (a near view with no member, or a tie on top, is scored by its set).
        let single = if self.multi_label {
            top.filter(|&(_, _, tied)| near && !tied).map(|(b, _, _)| b)
        } else {
            best
        };
        if let Some(b) = single {
            for t in 0..n {
                out[t] = self.best[t * n + b];
            }
            return out;
        }
        for t in 0..n {
            let row = &self.member[t * n..(t + 1) * n];
            out[t] = row
                .iter()
                .zip(&is_member[..n])
                .map(|(&(yes, no), &m)| if m { yes } else { no })
                .sum();
        }
        // The order of the set: which member scored best. `P(best = b | t, S)` is taken as
        // the held-out confusion restricted to the set's members (see the module doc).
        if let Some((b, _, false)) = top {
            for t in 0..n {
                let row = &self.best_p[t * n..(t + 1) * n];
                let in_set: f64 = row
                    .iter()
                    .zip(&is_member[..n])
                    .filter(|(_, m)| **m)
                    .map(|(p, _)| p)
                    .sum();
                out[t] += self.best[t * n + b] - in_set.ln();
            }
        }
        out
    }
}

/// The likelihood tables of every known model, and the fallback, over one class list.
#[derive(Debug, Clone)]
pub struct Likelihoods {
    models: HashMap<String, ModelLikelihood>,
    fallback: ModelLikelihood,
    weight: f64,
    near_m: f64,
    near_weight: f64,
    classes: Arc<ClassList>,
}

impl Likelihoods {
    /// No model known yet: everything uses the fallback.
    pub fn new(cfg: &FusionConfig, classes: Arc<ClassList>) -> Self {
        Self {
            models: HashMap::new(),
            fallback: ModelLikelihood::fallback(cfg, classes.len()),
            weight: cfg.evidence_weight,
            near_m: cfg.near_m,
            near_weight: cfg.near_weight,
            classes,
        }
    }

    /// Loads the calibration of a model (`robot-agent train` output).
    pub fn add_model(&mut self, model: &ModelInfo, cfg: &FusionConfig) -> Result<(), String> {
        let lik = ModelLikelihood::from_calibration(
            &model.calibration,
            &model.classes,
            model.multi_label,
            cfg,
            &self.classes,
        )?;
        self.models.insert(model.model_id.clone(), lik);
        Ok(())
    }

    /// Weighted `ln P(candidates | t)` of one observation.
    pub fn log_likelihood(&self, obs: &Observation) -> ClassVector {
        let table = self.models.get(&obs.model_id).unwrap_or(&self.fallback);
        let (p, r) = (obs.position, obs.robot_pose.position);
        let near = (p[0] - r[0]).hypot(p[1] - r[1]) < self.near_m;
        let mut l = table.log_likelihood_of(obs, &self.classes, near);
        let w = if near {
            self.weight * self.near_weight
        } else {
            self.weight
        };
        for v in l.iter_mut() {
            *v *= w;
        }
        l
    }
}

/// `ln Σ exp(v)`.
pub fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Posterior probabilities from summed log-likelihoods (uniform prior).
pub fn posterior(log_lik: &ClassVector) -> ClassVector {
    let z = log_sum_exp(log_lik);
    let mut p = ClassVector::zeros(log_lik.len());
    for (p, l) in p.iter_mut().zip(log_lik.iter()) {
        *p = (l - z).exp();
    }
    p
}

/// `ln P(S | track) − ln P(S | a new object)`: how much better an observation's candidate set
/// is explained by a track's posterior than by the uniform prior. Used by association to keep
/// close objects of different classes apart.
pub fn class_affinity(track_log_lik: &ClassVector, obs_log_lik: &ClassVector) -> f64 {
    let mut joint = *track_log_lik;
    for (j, o) in joint.iter_mut().zip(obs_log_lik.iter()) {
        *j += o;
    }
    let prior = log_sum_exp(obs_log_lik) - (obs_log_lik.len() as f64).ln();
    (log_sum_exp(&joint) - log_sum_exp(track_log_lik)) - prior
}

/// Status, best class and its probability from a posterior.
pub fn decide(
    post: &[f64],
    observations: u64,
    confirmed: bool,
    cfg: &FusionConfig,
) -> (ObjectStatus, Option<usize>, f64) {
    let (best, p) = post
        .iter()
        .copied()
        .enumerate()
        .fold(
            (0, f64::NEG_INFINITY),
            |a, (i, p)| if p > a.1 { (i, p) } else { a },
        );
    if !confirmed {
        return (ObjectStatus::Tentative, None, p);
    }
    if p >= cfg.resolve_confidence && observations >= cfg.min_observations {
        (ObjectStatus::Resolved, Some(best), p)
    } else {
        (ObjectStatus::Ambiguous, None, p)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn crossing_two_ambiguous_sets_resolves_their_intersection() {
        let cfg = FusionConfig::default();
        let list = ClassList::thesis();
        let k = list.len();
        let lik = ModelLikelihood::fallback(&cfg, k);
        let obs = |members: &[usize]| {
            let mut o: Observation =
                serde_json::from_str(include_str!("../../data/observation.json")).unwrap();
            o.candidates = (0..k)
                .map(|k| cartomatic_proto::Candidate {
                    class: list.name(k).to_owned(),
                    score: if members.contains(&k) { 0.9 } else { 0.1 },
                    member: members.contains(&k),
                })
                .collect();
            o.candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
            o
        };
        // {red_ball, orange_cylinder} ∩ {red_ball, fan} ∩ {red_ball, plant} = {red_ball}.
        let mut sum = ClassVector::zeros(k);
        for m in [[8, 5], [8, 7], [8, 9]] {
            let l = lik.log_likelihood(&obs(&m), &list);
            for t in 0..k {
                sum[t] += l[t];
            }
        }
        let p = posterior(&sum);
        let (status, best, conf) = decide(&p, 3, true, &cfg);
        assert_eq!(best, Some(8));
        assert_eq!(status, ObjectStatus::Resolved);
        assert!(conf > 0.95, "{conf}");
        // One ambiguous set alone stays ambiguous.
        let p1 = posterior(&lik.log_likelihood(&obs(&[8, 5]), &list));
        assert_eq!(decide(&p1, 1, true, &cfg).0, ObjectStatus::Ambiguous);
        assert!((p1[8] - p1[5]).abs() < 1e-12);
        // Affinity: a red-ball track explains a red-ball set better than the prior does, and
        // a white-box set worse.
        assert!(class_affinity(&sum, &lik.log_likelihood(&obs(&[8]), &list)) > 0.0);
        assert!(class_affinity(&sum, &lik.log_likelihood(&obs(&[3]), &list)) < -1.0);
    }

    /// A white box's set usually holds "fan" too, a fan's almost never holds "white box"
    /// (the demo model's held-out table): a {fan, white box} set is a white box's, even with
    /// "fan" on top, from the training database's distances. From nearer than any of them
    /// (a robot circling a fan at 0.55 m, `cartomatic-active` seed 25) the top class alone
    /// counts, at the near weight, since the sets there are not the ones the table measured.
    #[test]
    fn a_near_view_is_scored_by_its_best_class_alone() {
        let list = ClassList::thesis();
        let n = list.len();
        let (fan, white_box) = (list.index("fan").unwrap(), list.index("white_box").unwrap());
        let mut member_rate = vec![vec![0.0; n]; n];
        let mut best_rate = vec![vec![0.0; n]; n];
        for t in 0..n {
            member_rate[t][t] = 0.98;
            best_rate[t][t] = 1.0;
        }
        member_rate[fan][white_box] = 0.02;
        member_rate[white_box][fan] = 0.765;
        best_rate[white_box] = vec![0.0; n];
        best_rate[white_box][white_box] = 0.88;
        best_rate[white_box][fan] = 0.12;
        let model = ModelInfo {
            format_version: cartomatic_proto::model::MODEL_FORMAT_VERSION,
            model_id: "sha256:near".into(),
            multi_label: true,
            classes: list.names().to_vec(),
            calibration: Calibration {
                folds: 5,
                items: vec![50; n],
                member_rate,
                best_rate,
                score_edges: Vec::new(),
                score_histogram: Vec::new(),
            },
        };
        let view = |distance: f64| {
            let mut o: Observation =
                serde_json::from_str(include_str!("../../data/observation.json")).unwrap();
            o.model_id = model.model_id.clone();
            o.robot_pose.position = [o.position[0] - distance, o.position[1], 0.0];
            o.candidates = vec![
                cartomatic_proto::Candidate {
                    class: "fan".into(),
                    score: 0.84,
                    member: true,
                },
                cartomatic_proto::Candidate {
                    class: "white_box".into(),
                    score: 0.54,
                    member: true,
                },
            ];
            o
        };
        // ln P(view | fan) − ln P(view | white box).
        let odds = |cfg: &FusionConfig, distance: f64| {
            let mut lik = Likelihoods::new(cfg, Arc::new(list.clone()));
            lik.add_model(&model, cfg).unwrap();
            let l = lik.log_likelihood(&view(distance));
            l[fan] - l[white_box]
        };
        let cfg = FusionConfig::default();
        assert!(odds(&cfg, 2.0) < 0.0);
        assert!(odds(&cfg, cfg.near_m + 0.01) < 0.0);
        // Near: ln (P(best = fan | fan) / P(best = fan | white box)), Laplace-smoothed over
        // 50 items and 10 outcomes, times the near weight.
        let top_only = ((50.0 + 1.0) / 60.0f64).ln() - ((0.12 * 50.0 + 1.0) / 60.0f64).ln();
        let near = odds(&cfg, 0.55);
        assert!((near - cfg.near_weight * top_only).abs() < 1e-9, "{near}");
        assert!(near > 0.0);
        let never = FusionConfig { near_m: 0.0, ..cfg };
        assert!(odds(&never, 0.55) < 0.0);
    }

    #[test]
    fn the_near_settings_are_checked() {
        assert!(FusionConfig::default().validate().is_ok());
        let off = FusionConfig {
            near_m: 0.0,
            ..FusionConfig::default()
        };
        assert!(off.validate().is_ok());
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let cfg = FusionConfig {
                near_m: bad,
                ..FusionConfig::default()
            };
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("fusion.near_m"), "{bad}: {e}");
        }
        for bad in [0.0, 1.5, f64::NAN] {
            let cfg = FusionConfig {
                near_weight: bad,
                ..FusionConfig::default()
            };
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains("fusion.near_weight"), "{bad}: {e}");
        }
    }
}
