//! Writes the seed corpora of the fuzz targets into `fuzz/seeds/<target>/` (RELIABILITY.md,
//! "Fuzzing"): small, valid inputs of every format variant each reader handles, made from the
//! real Kinect files of `../shared/data/real`, the `Observation` example of `design.md`, the
//! hostile-message generator and the server's own MCAP writer.
//!
//! ```text
//! cargo run -p cartomatic-server --example fuzz_seeds [-- OUT_DIR]
//! ```
//!
//! Deterministic (fixed seeds): running it again rewrites the same files.

use anyhow::{Context, Result, bail};
use cartomatic_demo::hostile::{HostileKind, hostile};
use cartomatic_fusion::records::{AdminAction, AdminRecord};
use cartomatic_proto::{Observation, RobotStatus};
use cartomatic_server::log::{Channel, LogConfig, LogWriter, log_files};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

/// Points kept from each real cloud: enough for every field layout, small enough to mutate fast.
const CROP_POINTS: usize = 24;

fn main() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::args_os()
        .nth(1)
        .map_or_else(|| root.join("fuzz/seeds"), PathBuf::from);
    let real = root.join("../shared/data/real");
    let mut written = 0;
    written += pcd_seeds(&real, &out.join("pcd"))?;
    written += ply_seeds(&real, &out.join("ply"))?;
    let design = std::fs::read_to_string(root.join("../shared/docs/design.md"))
        .context("reading ../shared/docs/design.md")?;
    let example = design_example(&design)?;
    written += observation_seeds(&example, &out.join("observation"))?;
    written += mcap_seeds(&example, &out.join("mcap_replay"))?;
    println!("{written} seeds in {}", out.display());
    Ok(())
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<usize> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(name);
    std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
    Ok(1)
}

/// A PCD header split into its lines (up to and including `DATA ...`) and the data after it.
struct Pcd {
    header: Vec<String>,
    data: Vec<u8>,
}

impl Pcd {
    fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&bytes, path)
    }

    fn parse(bytes: &[u8], path: &Path) -> Result<Self> {
        let mut header = Vec::new();
        let mut at = 0;
        while let Some(len) = bytes[at..].iter().position(|&b| b == b'\n') {
            let line = String::from_utf8_lossy(&bytes[at..at + len]).into_owned();
            at += len + 1;
            let is_data = line.starts_with("DATA");
            header.push(line);
            if is_data {
                return Ok(Self {
                    header,
                    data: bytes[at..].to_vec(),
                });
            }
        }
        bail!("{}: no DATA line", path.display())
    }

    fn field(&self, key: &str) -> Vec<String> {
        self.header
            .iter()
            .find_map(|l| l.strip_prefix(key).map(str::to_owned))
            .map(|rest| rest.split_whitespace().map(str::to_owned).collect())
            .unwrap_or_default()
    }

    fn point_bytes(&self) -> usize {
        let sizes = self.field("SIZE ");
        let counts = self.field("COUNT ");
        sizes
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let c: usize = counts.get(i).and_then(|c| c.parse().ok()).unwrap_or(1);
                s.parse::<usize>().unwrap_or(4) * c
            })
            .sum()
    }

    /// The header for `width × height` points with `data` as the DATA kind.
    fn header_for(&self, width: usize, height: usize, data: &str) -> String {
        let mut s = String::new();
        for line in &self.header {
            let line = if line.starts_with("WIDTH") {
                format!("WIDTH {width}")
            } else if line.starts_with("HEIGHT") {
                format!("HEIGHT {height}")
            } else if line.starts_with("POINTS") {
                format!("POINTS {}", width * height)
            } else if line.starts_with("DATA") {
                format!("DATA {data}")
            } else {
                line.clone()
            };
            s.push_str(&line);
            s.push('\n');
        }
        s
    }
}

/// LZF with literal runs only (control byte `len - 1`, then up to 32 bytes): valid input for
/// the decompressor, and the fuzzer mutates back-references into it.
fn lzf_literal(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + data.len() / 32 + 1);
    for run in data.chunks(32) {
        out.push(u8::try_from(run.len() - 1).unwrap_or(31));
        out.extend_from_slice(run);
    }
    out
}

/// Rows of `n` points of a `binary` PCD, rearranged field by field as `binary_compressed` wants.
fn field_major(pcd: &Pcd, rows: &[u8], n: usize) -> Vec<u8> {
    let sizes = pcd.field("SIZE ");
    let counts = pcd.field("COUNT ");
    let step = pcd.point_bytes();
    let mut out = Vec::with_capacity(rows.len());
    let mut offset = 0;
    for (i, s) in sizes.iter().enumerate() {
        let c: usize = counts.get(i).and_then(|c| c.parse().ok()).unwrap_or(1);
        let w = s.parse::<usize>().unwrap_or(4) * c;
        for p in 0..n {
            out.extend_from_slice(&rows[p * step + offset..p * step + offset + w]);
        }
        offset += w;
    }
    out
}

fn pcd_seeds(real: &Path, dir: &Path) -> Result<usize> {
    let sources = [
        "format_samples/colored_cloud_binary.pcd",
        "format_samples/kiwi_inputCloud0_binary.pcd",
        "objects/wrgbd_apple_1_1_1.pcd",
        "labeled_mosd/test0.pcd",
        "scenes/five_people.pcd",
    ];
    let mut n = 0;
    for src in sources {
        let mut pcd = Pcd::read(&real.join(src))?;
        if pcd
            .field("DATA ")
            .first()
            .is_some_and(|k| k == "binary_compressed")
        {
            // Compressed sources (the labelled mOSD scenes): decoded, cropped and written as
            // `binary` with their labels; the branch below compresses them again.
            let mut cloud = cartomatic_perception::io::read_pcd(&real.join(src))?;
            cloud.xyz.truncate(CROP_POINTS);
            cloud.rgb.truncate(CROP_POINTS);
            if let Some(l) = cloud.labels.as_mut() {
                l.truncate(CROP_POINTS);
            }
            pcd = Pcd::parse(
                &cartomatic_perception::io::encode_pcd(&cloud),
                Path::new(src),
            )?;
        }
        let stem = Path::new(src)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("cloud");
        let kind = pcd.field("DATA ").first().cloned().unwrap_or_default();
        match kind.as_str() {
            "ascii" => {
                let lines: Vec<&[u8]> = pcd.data.split(|&b| b == b'\n').take(CROP_POINTS).collect();
                let mut bytes = pcd.header_for(lines.len(), 1, "ascii").into_bytes();
                for l in lines {
                    bytes.extend_from_slice(l);
                    bytes.push(b'\n');
                }
                n += write(dir, &format!("{stem}-ascii.pcd"), &bytes)?;
            }
            "binary" => {
                let step = pcd.point_bytes();
                // Organised sources stay organised: a 6 × 4 window of the first rows.
                let (w, h) = if pcd.field("HEIGHT ").first().is_some_and(|h| h != "1") {
                    (6, 4)
                } else {
                    (CROP_POINTS, 1)
                };
                let rows = &pcd.data[..(w * h * step).min(pcd.data.len())];
                let mut bytes = pcd.header_for(w, h, "binary").into_bytes();
                bytes.extend_from_slice(rows);
                n += write(dir, &format!("{stem}-binary.pcd"), &bytes)?;
                let raw = field_major(&pcd, rows, w * h);
                let lzf = lzf_literal(&raw);
                let mut bytes = pcd.header_for(w, h, "binary_compressed").into_bytes();
                bytes.extend_from_slice(&u32::try_from(lzf.len())?.to_le_bytes());
                bytes.extend_from_slice(&u32::try_from(raw.len())?.to_le_bytes());
                bytes.extend_from_slice(&lzf);
                n += write(dir, &format!("{stem}-binary_compressed.pcd"), &bytes)?;
            }
            other => bail!("{src}: DATA {other} not expected among the seeds"),
        }
    }
    Ok(n)
}

fn ply_seeds(real: &Path, dir: &Path) -> Result<usize> {
    let cloud =
        cartomatic_perception::io::read_pcd(&real.join("format_samples/colored_cloud_binary.pcd"))?;
    let pts: Vec<([f32; 3], [u8; 3])> = cloud
        .xyz
        .iter()
        .zip(&cloud.rgb)
        .take(CROP_POINTS)
        .map(|(p, c)| (*p, *c))
        .collect();
    let k = pts.len();
    let mut n = 0;
    // ascii, with a face list before and after the vertices.
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment from colored_cloud_binary.pcd\nelement face 1\n\
         property list uchar int vertex_indices\nelement vertex {k}\nproperty float x\n\
         property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
         3 0 1 2\n"
    );
    for (p, c) in &pts {
        s.push_str(&format!(
            "{} {} {} {} {} {}\n",
            p[0], p[1], p[2], c[0], c[1], c[2]
        ));
    }
    s.push_str("3 2 1 0\n");
    n += write(dir, "ascii-faces.ply", s.as_bytes())?;
    // binary little-endian, float coordinates and uchar colours.
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {k}\nproperty float x\n\
         property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n\
         property uchar blue\nend_header\n"
    )
    .into_bytes();
    for (p, c) in &pts {
        for v in p {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(c);
    }
    n += write(dir, "binary-float-uchar.ply", &b)?;
    // binary little-endian, double coordinates, float colours, an extra int property.
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {k}\nproperty double x\n\
         property double y\nproperty double z\nproperty int intensity\nproperty float red\n\
         property float green\nproperty float blue\nend_header\n"
    )
    .into_bytes();
    for (i, (p, c)) in pts.iter().enumerate() {
        for v in p {
            b.extend_from_slice(&f64::from(*v).to_le_bytes());
        }
        b.extend_from_slice(&i32::try_from(i)?.to_le_bytes());
        for v in c {
            b.extend_from_slice(&(f32::from(*v) / 255.0).to_le_bytes());
        }
    }
    n += write(dir, "binary-double-float.ply", &b)?;
    // Coordinates only.
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {k}\nproperty float x\nproperty float y\n\
         property float z\nend_header\n"
    );
    for (p, _) in &pts {
        s.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    n += write(dir, "ascii-xyz.ply", s.as_bytes())?;
    Ok(n)
}

/// The first ```json block after the `Observation` heading of design.md, as an observation.
fn design_example(design: &str) -> Result<Observation> {
    let after = design
        .find("Observation")
        .map(|i| &design[i..])
        .context("design.md has no Observation section")?;
    let start = after.find("```json").context("no ```json block")? + "```json".len();
    let end = after[start..]
        .find("```")
        .context("unterminated ```json block")?;
    serde_json::from_str(&after[start..start + end]).context("decoding design.md's example")
}

/// The example moved to `(x, y)` as frame `seq` of `robot`.
fn variant(example: &Observation, robot: &str, seq: u64, x: f64, y: f64) -> Observation {
    let mut o = example.clone();
    o.robot_id = robot.to_owned();
    o.frame_seq = seq;
    o.stamp_ns = example.stamp_ns + seq * 200_000_000;
    o.position[0] = x;
    o.position[1] = y;
    o
}

fn observation_seeds(example: &Observation, dir: &Path) -> Result<usize> {
    let mut n = 0;
    let mut json = format!("cartomatic/v1/robots/{}/observations\n", example.robot_id).into_bytes();
    json.extend_from_slice(&serde_json::to_vec_pretty(example)?);
    n += write(dir, "design-example.json", &json)?;
    let compact = serde_json::to_vec(&variant(example, "r1", 7, 1.5, 2.0))?;
    n += write(dir, "r1-compact.json", &compact)?;
    let mut keyed = b"cartomatic/v1/robots/r3/observations\n".to_vec();
    keyed.extend_from_slice(&serde_json::to_vec(&variant(example, "r3", 2, 3.0, 1.0))?);
    n += write(dir, "r3-with-key.json", &keyed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let valid = variant(example, "r1", 9, 2.0, 2.0);
    for kind in HostileKind::ALL {
        let (key, payload) = hostile(kind, &valid, &mut rng);
        // Oversize payloads only test the size check, which the fuzzer reaches by itself.
        if payload.len() > 64 * 1024 {
            continue;
        }
        let mut bytes = format!("{key}\n").into_bytes();
        bytes.extend_from_slice(&payload);
        n += write(dir, &format!("hostile-{kind:?}.bin").to_lowercase(), &bytes)?;
    }
    Ok(n)
}

fn mcap_seeds(example: &Observation, dir: &Path) -> Result<usize> {
    let mut n = 0;
    let tmp = std::env::temp_dir().join(format!("cartomatic-fuzz-seeds-{}", std::process::id()));
    for (name, zstd, chunk_size) in [
        ("zstd", true, 1024 * 1024),
        ("plain-small-chunks", false, 2048),
    ] {
        let log_dir = tmp.join(name);
        let _ = std::fs::remove_dir_all(&log_dir);
        let cfg = LogConfig {
            dir: log_dir.clone(),
            zstd,
            chunk_size,
            ..LogConfig::default()
        };
        let mut w = LogWriter::create(&cfg)?;
        let mut t = example.stamp_ns;
        // Two objects seen by two robots over three frames, a status, then admin actions.
        let mut ids: Vec<String> = Vec::new();
        for seq in 0..3 {
            for (robot, dx) in [("r1", 0.0), ("r2", 0.02)] {
                for (k, (x, y)) in [(1.0, 1.0), (3.0, 2.0)].into_iter().enumerate() {
                    let mut o = variant(example, robot, seq, x + dx, y);
                    o.object_index = u32::try_from(k)?;
                    if ids.len() == k {
                        ids.push(cartomatic_fusion::world::first_observation_id(&o));
                    }
                    t += 1_000_000;
                    w.write(Channel::Observations, t, &serde_json::to_vec(&o)?)?;
                }
            }
        }
        let status = RobotStatus {
            robot_id: "r1".to_owned(),
            stamp_ns: t,
            pose: Some(example.robot_pose.clone()),
            frames_processed: 3,
            frames_dropped: 0,
            observations_published: 6,
            observations_evicted: 0,
            frame_rate_hz: 5.0,
            processing_ms_p50: 40.0,
            processing_ms_p99: 90.0,
            errors: Default::default(),
            model_id: example.model_id.clone(),
            version: "0.1.0".to_owned(),
        };
        w.write(Channel::RobotStatus, t + 1, &serde_json::to_vec(&status)?)?;
        let admin = [
            AdminAction::SetClass {
                object_id: ids[0].clone(),
                class: "fan".to_owned(),
            },
            AdminAction::Merge {
                keep: ids[0].clone(),
                absorb: ids[1].clone(),
            },
        ];
        for (i, action) in admin.into_iter().enumerate() {
            let record = AdminRecord {
                stamp_ns: t + 2 + u64::try_from(i)?,
                actor: "token".to_owned(),
                action,
            };
            w.write(
                Channel::Admin,
                record.stamp_ns,
                &serde_json::to_vec(&record)?,
            )?;
        }
        w.finish()?;
        let files = log_files(&log_dir)?;
        let file = files.first().context("the writer left no file")?;
        let bytes = std::fs::read(file)?;
        n += write(dir, &format!("{name}.mcap"), &bytes)?;
        // A crash: the same file cut inside its data (no footer, a partial chunk): the longest
        // prefix, on a 64-byte step, that replays to less than the whole file.
        let applied = |b: &[u8]| {
            let r = cartomatic_server::fuzz::mcap_replay(b);
            r.observations + r.statuses + r.admin_actions
        };
        let whole = applied(&bytes);
        let cut = (1..bytes.len() / 64)
            .rev()
            .map(|k| k * 64)
            .find(|&len| applied(&bytes[..len]) < whole)
            .context("no prefix of the log loses a record")?;
        n += write(dir, &format!("{name}-cut.mcap"), &bytes[..cut])?;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(n)
}
