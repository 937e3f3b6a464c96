//! The synthetic world of the load benchmark: objects on a grid, robots that see their neighbours, observation payloads written directly.

use super::*;

/// Grid spacing of the objects (m).
pub(super) const SPACING: f64 = 1.5;
/// Position of the first object (m).
pub(super) const ORIGIN: f64 = 1.0;
/// Standard deviation of the position noise in x and y (m).
pub(super) const NOISE_XY: f64 = 0.03;
/// The position covariance every observation carries (m²).
pub(super) const COVARIANCE: [[f64; 3]; 3] =
    [[0.004, 0.0, 0.0], [0.0, 0.004, 0.0], [0.0, 0.0, 0.001]];

/// Colour (hue in turns, saturation, value) of each class of [`THESIS_CLASSES`].
pub(super) const CLASS_HSV: [[f64; 3]; 10] = [
    [0.0, 0.1, 0.1],   // black_chair
    [0.6, 0.3, 0.3],   // wheeled_chair
    [0.15, 0.8, 0.9],  // yellow_chair
    [0.0, 0.05, 0.95], // white_box
    [0.6, 0.8, 0.7],   // blue_box
    [0.08, 0.9, 0.9],  // orange_cylinder
    [0.33, 0.8, 0.6],  // green_cylinder
    [0.0, 0.1, 0.5],   // fan
    [0.0, 0.9, 0.8],   // red_ball
    [0.3, 0.6, 0.4],   // plant
];

/// One object of the simulated arena.
#[derive(Debug, Clone)]
pub(super) struct Object {
    pub(super) centre: [f64; 3],
    pub(super) class: usize,
    pub(super) size: [f64; 3],
}

/// The fields of an observation after `robot_pose`, serialized once per variant.
#[derive(Serialize)]
pub(super) struct Body<'a> {
    pub(super) position: [f64; 3],
    pub(super) position_covariance: [[f64; 3]; 3],
    pub(super) size: [f64; 3],
    pub(super) point_count: u64,
    pub(super) features: Vec<f64>,
    pub(super) candidates: Vec<Candidate>,
    pub(super) classifier: &'a str,
    pub(super) model_id: &'a str,
}

/// Objects on a grid, each robot spot's neighbourhood and pose, and pre-serialized observation
/// bodies (`variants` per object).
#[derive(Debug)]
pub(super) struct World {
    pub(super) objects: Vec<Object>,
    /// Object indices in the order robots walk them (boustrophedon over the grid).
    pub(super) walk: Vec<usize>,
    /// For each object (a robot spot), the objects seen from there, nearest first.
    pub(super) neighbours: Vec<Vec<usize>>,
    /// For each spot, `"robot_pose":{...}`.
    pub(super) poses: Vec<Vec<u8>>,
    /// `bodies[object * variants + v]`: `"position":...,"model_id":"..."}` (no leading brace).
    pub(super) bodies: Vec<Vec<u8>>,
    pub(super) variants: usize,
}

/// A standard normal sample (Box-Muller).
pub(super) fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.r#gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Columns of the grid of `n` objects (40 for 1000: a 40 x 25 grid).
pub(super) fn grid_columns(n: usize) -> usize {
    ((n as f64 * 1.6).sqrt().ceil() as usize).clamp(1, n.max(1))
}

impl World {
    pub(super) fn new(n: usize, per_frame: usize, variants: usize, seed: u64) -> Result<Self> {
        if n == 0 || per_frame == 0 || variants == 0 {
            bail!("--objects, --objects-per-frame and --variants must be positive");
        }
        let cols = grid_columns(n);
        let rows = n.div_ceil(cols);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let objects: Vec<Object> = (0..n)
            .map(|k| {
                let (i, j) = (k % cols, k / cols);
                let mut size = [0.0f64; 3];
                for s in &mut size {
                    *s = rng.gen_range(0.2..=0.8);
                }
                size.sort_by(|a, b| b.total_cmp(a));
                Object {
                    centre: [
                        ORIGIN + SPACING * i as f64,
                        ORIGIN + SPACING * j as f64,
                        0.5 * size[1],
                    ],
                    class: rng.gen_range(0..THESIS_CLASSES.len()),
                    size,
                }
            })
            .collect();
        let mut walk = Vec::with_capacity(n);
        for j in 0..rows {
            let row: Vec<usize> = (0..cols).map(|i| j * cols + i).filter(|&k| k < n).collect();
            if j % 2 == 0 {
                walk.extend(row);
            } else {
                walk.extend(row.into_iter().rev());
            }
        }
        let per_frame = per_frame.min(n);
        let radius = (per_frame as f64).sqrt().ceil() as isize;
        let neighbours = (0..n)
            .map(|k| {
                let (i, j) = ((k % cols) as isize, (k / cols) as isize);
                let mut near: Vec<(isize, usize)> = Vec::new();
                for dj in -radius..=radius {
                    for di in -radius..=radius {
                        let (x, y) = (i + di, j + dj);
                        if x < 0 || y < 0 || x >= cols as isize {
                            continue;
                        }
                        let m = y as usize * cols + x as usize;
                        if m < n {
                            near.push((di * di + dj * dj, m));
                        }
                    }
                }
                near.sort();
                let mut out: Vec<usize> = near.into_iter().map(|(_, m)| m).collect();
                if out.len() < per_frame {
                    // A tiny or oddly shaped grid: fill up with the nearest by index.
                    let more: Vec<usize> = (0..n).filter(|m| !out.contains(m)).collect();
                    out.extend(more);
                }
                out.truncate(per_frame);
                out
            })
            .collect();
        // The robot stands between its spot's object and the neighbours below-left of it,
        // facing the object.
        let poses = objects
            .iter()
            .map(|o| {
                let yaw = std::f64::consts::FRAC_PI_4;
                let pose = Pose {
                    position: [o.centre[0] - 0.75, o.centre[1] - 0.75, 0.0],
                    orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
                };
                let mut v = b"\"robot_pose\":".to_vec();
                serde_json::to_writer(&mut v, &pose).context("encoding a pose")?;
                Ok(v)
            })
            .collect::<Result<Vec<_>>>()?;
        let mut bodies = Vec::with_capacity(n * variants);
        for o in &objects {
            for _ in 0..variants {
                bodies.push(body(o, &mut rng)?);
            }
        }
        Ok(Self {
            objects,
            walk,
            neighbours,
            poses,
            bodies,
            variants,
        })
    }
}

/// One noisy observation of `o`, serialized from `position` on (no leading brace).
pub(super) fn body(o: &Object, rng: &mut impl Rng) -> Result<Vec<u8>> {
    let position = [
        o.centre[0] + NOISE_XY * gaussian(rng),
        o.centre[1] + NOISE_XY * gaussian(rng),
        o.centre[2],
    ];
    let mut size: [f64; 3] = o.size.map(|s| (s + 0.01 * gaussian(rng)).max(0.05));
    size.sort_by(|a, b| b.total_cmp(a));
    let [h, s, v] = CLASS_HSV[o.class];
    let mut features = Vec::with_capacity(12);
    features.extend(size);
    features.extend(size.map(|e| e / 12f64.sqrt()));
    let angle = std::f64::consts::TAU * h;
    features.extend([
        s * angle.cos() + 0.02 * gaussian(rng),
        s * angle.sin() + 0.02 * gaussian(rng),
        v + 0.02 * gaussian(rng),
    ]);
    for _ in 0..3 {
        features.push(0.01 + 0.005 * rng.r#gen::<f64>());
    }
    // The multi-label set: the true class with probability 0.9, each other with 0.15, never
    // empty; members score above every non-member.
    let mut member: Vec<bool> = (0..THESIS_CLASSES.len())
        .map(|c| rng.gen_bool(if c == o.class { 0.9 } else { 0.15 }))
        .collect();
    if !member.iter().any(|&m| m) {
        member[o.class] = true;
    }
    let mut candidates: Vec<Candidate> = THESIS_CLASSES
        .iter()
        .zip(member)
        .map(|(class, member)| Candidate {
            class: (*class).to_string(),
            score: if member {
                rng.gen_range(0.5..1.0)
            } else {
                rng.gen_range(0.0..0.45)
            },
            member,
        })
        .collect();
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let body = Body {
        position,
        position_covariance: COVARIANCE,
        size,
        point_count: rng.gen_range(300..5000),
        features,
        candidates,
        classifier: "rbf-split-merge",
        model_id: "sha256:loadgen",
    };
    let mut v = serde_json::to_vec(&body).context("encoding an observation")?;
    v.remove(0); // the leading '{'
    Ok(v)
}

/// Writes one observation: the identity fields, then the spot's pose and the variant's body.
#[allow(clippy::too_many_arguments)]
pub(super) fn write_observation(
    out: &mut Vec<u8>,
    robot_id: &str,
    session: u32,
    frame_seq: u64,
    object_index: u32,
    stamp_ns: u64,
    pose: &[u8],
    body: &[u8],
) {
    out.clear();
    out.reserve(96 + robot_id.len() + pose.len() + body.len());
    out.extend_from_slice(b"{\"robot_id\":\"");
    out.extend_from_slice(robot_id.as_bytes());
    // Writing to a Vec cannot fail.
    let _ = write!(
        out,
        "\",\"session\":{session},\"frame_seq\":{frame_seq},\"object_index\":{object_index},\"stamp_ns\":{stamp_ns},"
    );
    out.extend_from_slice(pose);
    out.push(b',');
    out.extend_from_slice(body);
}

/// The id of simulated robot `r` of `robots`: `load-007` (at least three digits).
pub(super) fn robot_name(r: usize, robots: usize) -> String {
    let width = robots.saturating_sub(1).to_string().len().max(3);
    format!("load-{r:0width$}")
}

/// One simulated robot.
#[derive(Debug)]
pub(super) struct Robot {
    pub(super) id: String,
    pub(super) key: String,
    /// Frames published so far.
    pub(super) frames: u64,
    /// Where it started in the walk.
    pub(super) start: usize,
    pub(super) rng: ChaCha8Rng,
}

// ---------------------------------------------------------------------------------------------
// publish
// ---------------------------------------------------------------------------------------------
