//! `cartomatic-loadgen publish`: robots publishing observations at full rate, one thread per worker.

use super::*;

/// A plain or an advanced publisher.
pub(super) enum Publisher {
    Raw(zenoh::pubsub::Publisher<'static>),
    Advanced(zenoh_ext::AdvancedPublisher<'static>),
}

impl Publisher {
    pub(super) fn put(&self, payload: Vec<u8>) -> zenoh::Result<()> {
        match self {
            Publisher::Raw(p) => p.put(payload).wait(),
            Publisher::Advanced(p) => p.put(payload).wait(),
        }
    }

    pub(super) fn matching(&self) -> zenoh::Result<bool> {
        Ok(match self {
            Publisher::Raw(p) => p.matching_status().wait()?.matching(),
            Publisher::Advanced(p) => p.matching_status().wait()?.matching(),
        })
    }
}

/// What one publishing thread does.
pub(super) struct Worker {
    pub(super) robots: Vec<Robot>,
    pub(super) publishers: Vec<Publisher>,
    /// Observations this worker publishes (count mode).
    pub(super) quota: Option<u64>,
    /// Its share of the rate (observations/s; 0: unpaced).
    pub(super) rate: f64,
}

/// Counters shared with the progress reporter.
#[derive(Debug, Default)]
pub(super) struct Progress {
    pub(super) published: AtomicU64,
    pub(super) bytes: AtomicU64,
    pub(super) errors: AtomicU64,
    /// Times a session lost a peer or router it had when publishing started.
    pub(super) disconnects: AtomicU64,
}

/// The peers and routers `session` is connected to.
pub(super) fn neighbours_of(session: &zenoh::Session) -> BTreeSet<String> {
    let info = session.info();
    let mut out: BTreeSet<String> = info.peers_zid().wait().map(|z| z.to_string()).collect();
    out.extend(info.routers_zid().wait().map(|z| z.to_string()));
    out
}

/// The JSON summary of `publish`.
#[derive(Debug, Serialize)]
pub(super) struct PublishSummary {
    pub(super) command: &'static str,
    pub(super) mode: &'static str,
    pub(super) robots: usize,
    pub(super) objects: usize,
    pub(super) sessions: usize,
    pub(super) published: u64,
    pub(super) errors: u64,
    /// Times a session lost a peer it had at the start (a closed transport: samples put
    /// meanwhile are lost unless recovered from the cache).
    pub(super) disconnects: u64,
    pub(super) bytes: u64,
    pub(super) mean_payload_bytes: f64,
    pub(super) elapsed_s: f64,
    pub(super) rate_per_s: f64,
    pub(super) mb_per_s: f64,
    pub(super) target_rate_per_s: f64,
    pub(super) start_unix_ns: u64,
    pub(super) end_unix_ns: u64,
}

pub(super) fn publish(a: &PublishArgs) -> Result<()> {
    if a.robots == 0 || a.sessions == 0 {
        bail!("--robots and --sessions must be positive");
    }
    if !(a.rate >= 0.0 && a.rate.is_finite()) {
        bail!("--rate must be a finite number >= 0");
    }
    if let Some(d) = a.duration
        && !(d > 0.0 && d.is_finite())
    {
        bail!("--duration must be a positive number of seconds");
    }
    let t0 = Instant::now();
    let world = Arc::new(World::new(
        a.objects,
        a.objects_per_frame,
        a.variants,
        a.seed,
    )?);
    tracing::info!(
        objects = world.objects.len(),
        variants = world.variants,
        mean_body_bytes =
            world.bodies.iter().map(Vec::len).sum::<usize>() as f64 / world.bodies.len() as f64,
        ms = t0.elapsed().as_millis() as u64,
        "world generated"
    );
    let sessions = a.sessions.min(a.robots);
    let mut zenoh_args = a.zenoh.clone();
    if zenoh_args.zenoh_config.is_none()
        && zenoh_args.connect.is_empty()
        && zenoh_args.listen.is_empty()
    {
        zenoh_args.connect = vec!["tcp/127.0.0.1:7447".to_string()];
    }
    let mut config = zenoh_args.config().context("zenoh configuration")?;
    let block_timeout = a
        .block_timeout
        .or(a.zenoh.zenoh_config.is_none().then_some(60.0));
    if let Some(secs) = block_timeout {
        if !(secs > 0.0 && secs.is_finite()) {
            bail!("--block-timeout must be a positive number of seconds");
        }
        let micros = (secs * 1e6).round() as i64;
        config
            .insert_json5(
                "transport/link/tx/queue/congestion_control/block/wait_before_close",
                &micros.to_string(),
            )
            .map_err(|e| anyhow::anyhow!("{e}"))
            .context("setting the block timeout")?;
    }
    let mut workers: Vec<Worker> = (0..sessions)
        .map(|_| Worker {
            robots: Vec::new(),
            publishers: Vec::new(),
            quota: None,
            rate: 0.0,
        })
        .collect();
    for r in 0..a.robots {
        let id = robot_name(r, a.robots);
        let key = keys::observations(&id).with_context(|| format!("robot id {id}"))?;
        let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
        rng.set_stream(1 + r as u64);
        let start = r * world.walk.len() / a.robots;
        if let Some(w) = workers.get_mut(r % sessions) {
            w.robots.push(Robot {
                id,
                key,
                frames: 0,
                start,
                rng,
            });
        }
    }
    // Shares of the count and of the rate, by robots.
    let mut assigned = 0u64;
    for (k, w) in workers.iter_mut().enumerate() {
        let share = w.robots.len() as f64 / a.robots as f64;
        w.rate = a.rate * share;
        if let Some(count) = a.count {
            let upto = count * (k as u64 + 1) / sessions as u64;
            w.quota = Some(upto - assigned);
            assigned = upto;
        }
    }

    let mut opened = Vec::with_capacity(sessions);
    for k in 0..sessions {
        let session = zenoh::open(config.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("opening zenoh session {k}"))?;
        opened.push(session);
    }
    let deadline = Instant::now() + Duration::from_secs_f64(a.connect_timeout.max(0.0));
    for (k, s) in opened.iter().enumerate() {
        loop {
            let info = s.info();
            if info.peers_zid().wait().next().is_some()
                || info.routers_zid().wait().next().is_some()
            {
                break;
            }
            if Instant::now() > deadline {
                bail!(
                    "zenoh session {k} saw no peer or router within {} s (endpoints {:?})",
                    a.connect_timeout,
                    zenoh_args.connect
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    for (w, session) in workers.iter_mut().zip(&opened) {
        for robot in &w.robots {
            let builder = session
                .declare_publisher(robot.key.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(CongestionControl::Block);
            let publisher = if a.raw {
                Publisher::Raw(
                    builder
                        .wait()
                        .map_err(|e| anyhow::anyhow!("{e}"))
                        .with_context(|| format!("declaring the publisher of {}", robot.id))?,
                )
            } else {
                Publisher::Advanced(
                    builder
                        .cache(CacheConfig::default().max_samples(a.cache_samples.max(1)))
                        // No heartbeat here (the agent has one, at 5 Hz it is harmless): under
                        // sustained Block congestion, zenoh 1.10's heartbeat task and blocked
                        // puts deadlock in the transport pipeline (seen with gdb: the
                        // heartbeat waits on StageIn, the TX task on Current). With a
                        // continuous stream, gaps are detected from the next sample's
                        // sequence number instead.
                        .sample_miss_detection(MissDetectionConfig::default())
                        .publisher_detection()
                        .wait()
                        .map_err(|e| anyhow::anyhow!("{e}"))
                        .with_context(|| format!("declaring the publisher of {}", robot.id))?,
                )
            };
            w.publishers.push(publisher);
        }
    }
    let deadline = Instant::now() + Duration::from_secs_f64(a.match_timeout.max(0.0));
    for w in &workers {
        for (robot, p) in w.robots.iter().zip(&w.publishers) {
            while !p
                .matching()
                .map_err(|e| anyhow::anyhow!("{e}"))
                .context("matching status")?
            {
                if Instant::now() > deadline {
                    bail!(
                        "no subscriber matched {} within {} s: is the sink or server running?",
                        robot.key,
                        a.match_timeout
                    );
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    if !a.raw {
        std::thread::sleep(Duration::from_millis(a.settle_ms));
    }
    tracing::info!(
        sessions,
        robots = a.robots,
        mode = if a.raw { "raw" } else { "advanced" },
        "connected and matched; publishing"
    );

    let progress = Arc::new(Progress::default());
    let barrier = Arc::new(Barrier::new(sessions + 1));
    let run_for = a.duration.map(Duration::from_secs_f64);
    let per_frame = a.objects_per_frame.min(world.objects.len());
    let mut handles = Vec::with_capacity(sessions);
    for (k, w) in workers.into_iter().enumerate() {
        let (world, progress, barrier) = (world.clone(), progress.clone(), barrier.clone());
        let seq_start = a.seq_start;
        let handle = std::thread::Builder::new()
            .name(format!("publish-{k}"))
            .spawn(move || {
                run_worker(
                    w, &world, &progress, &barrier, run_for, per_frame, seq_start,
                )
            })
            .context("starting a publishing thread")?;
        handles.push(handle);
    }
    if let Some(path) = &a.started_file {
        std::fs::write(path, b"")
            .with_context(|| format!("creating the started file {}", path.display()))?;
    }
    let start_unix_ns = now_ns();
    let start = Instant::now();
    barrier.wait();
    let reporter_done = Arc::new(AtomicBool::new(false));
    let reporter = {
        let (progress, done) = (progress.clone(), reporter_done.clone());
        let watched: Vec<(zenoh::Session, BTreeSet<String>)> = opened
            .iter()
            .map(|s| (s.clone(), neighbours_of(s)))
            .collect();
        std::thread::spawn(move || report_progress(&progress, &done, start, &watched))
    };
    let mut end = start;
    for h in handles {
        match h.join() {
            Ok(t) => end = end.max(t),
            Err(_) => bail!("a publishing thread panicked"),
        }
    }
    let end_unix_ns = now_ns();
    reporter_done.store(true, Ordering::SeqCst);
    let _ = reporter.join();
    std::thread::sleep(Duration::from_millis(a.linger_ms));
    for s in opened {
        let _ = s.close().wait();
    }
    let elapsed = end.duration_since(start).as_secs_f64().max(1e-9);
    let published = progress.published.load(Ordering::SeqCst);
    let bytes = progress.bytes.load(Ordering::SeqCst);
    let errors = progress.errors.load(Ordering::SeqCst);
    let disconnects = progress.disconnects.load(Ordering::SeqCst);
    print_json(&PublishSummary {
        command: "publish",
        mode: if a.raw { "raw" } else { "advanced" },
        robots: a.robots,
        objects: world.objects.len(),
        sessions,
        published,
        errors,
        disconnects,
        bytes,
        mean_payload_bytes: bytes as f64 / published.max(1) as f64,
        elapsed_s: elapsed,
        rate_per_s: published as f64 / elapsed,
        mb_per_s: bytes as f64 / elapsed / 1e6,
        target_rate_per_s: a.rate,
        start_unix_ns,
        end_unix_ns,
    })?;
    if errors > 0 {
        bail!("{errors} puts failed");
    }
    Ok(())
}

/// Logs the progress once a second until `done`, and counts the sessions' lost peers.
pub(super) fn report_progress(
    progress: &Progress,
    done: &AtomicBool,
    start: Instant,
    sessions: &[(zenoh::Session, BTreeSet<String>)],
) {
    let mut last = (Instant::now(), 0u64);
    let mut lost = vec![false; sessions.len()];
    while !done.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(100));
        for (k, (session, initial)) in sessions.iter().enumerate() {
            let now = neighbours_of(session);
            let missing = !initial.is_subset(&now);
            if missing && !lost[k] {
                progress.disconnects.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    session = k,
                    "lost a peer: samples put now are not delivered"
                );
            }
            lost[k] = missing;
        }
        if last.0.elapsed() >= Duration::from_secs(1) {
            let n = progress.published.load(Ordering::Relaxed);
            let rate = (n - last.1) as f64 / last.0.elapsed().as_secs_f64();
            tracing::info!(
                published = n,
                rate = rate.round(),
                elapsed_s = start.elapsed().as_secs_f64().round(),
                "progress"
            );
            last = (Instant::now(), n);
        }
    }
}

/// Publishes a worker's robots round-robin, one frame at a time, until its quota or the
/// duration; returns when its last put returned.
pub(super) fn run_worker(
    mut w: Worker,
    world: &World,
    progress: &Progress,
    barrier: &Barrier,
    run_for: Option<Duration>,
    per_frame: usize,
    seq_start: u64,
) -> Instant {
    barrier.wait();
    let start = Instant::now();
    let mut sent = 0u64;
    let mut buf = Vec::new();
    let n = world.walk.len();
    'run: loop {
        for (robot, publisher) in w.robots.iter_mut().zip(&w.publishers) {
            if w.quota.is_some_and(|q| sent >= q) || run_for.is_some_and(|d| start.elapsed() >= d) {
                break 'run;
            }
            let spot = world.walk[(robot.start + robot.frames as usize) % n];
            let frame_seq = seq_start + robot.frames;
            // A later run (a higher `--seq-start`) is a new run of each robot, as a restarted
            // agent's is: its frame numbers do not jump within one run (`frame_jump`).
            let session = 1 + u32::try_from(seq_start / 1_000_000).unwrap_or(u32::MAX - 1);
            let stamp_ns = now_ns();
            let mut bytes = 0u64;
            let mut frame_sent = 0u64;
            for (index, &object) in world.neighbours[spot].iter().take(per_frame).enumerate() {
                if w.quota.is_some_and(|q| sent + frame_sent >= q) {
                    break;
                }
                let variant = robot.rng.gen_range(0..world.variants);
                write_observation(
                    &mut buf,
                    &robot.id,
                    session,
                    frame_seq,
                    index as u32,
                    stamp_ns,
                    &world.poses[spot],
                    &world.bodies[object * world.variants + variant],
                );
                bytes += buf.len() as u64;
                frame_sent += 1;
                if publisher.put(std::mem::take(&mut buf)).is_err() {
                    progress.errors.fetch_add(1, Ordering::Relaxed);
                }
            }
            robot.frames += 1;
            sent += frame_sent;
            progress.published.fetch_add(frame_sent, Ordering::Relaxed);
            progress.bytes.fetch_add(bytes, Ordering::Relaxed);
            if w.rate > 0.0 {
                // Observation `sent` is due `sent / rate` seconds after the start.
                let due = Duration::from_secs_f64(sent as f64 / w.rate);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
        }
    }
    Instant::now()
}

// ---------------------------------------------------------------------------------------------
// sink
// ---------------------------------------------------------------------------------------------
