//! `cartomatic-loadgen sink`: the raw Zenoh peer of the benchmark, counting what arrives.

use super::*;

/// What the sink's callback counts.
#[derive(Debug, Default)]
pub(super) struct SinkCounters {
    pub(super) received: AtomicU64,
    pub(super) bytes: AtomicU64,
    pub(super) invalid: AtomicU64,
    /// ns after the sink's start, plus one (0: none yet).
    pub(super) first_ns: AtomicU64,
    pub(super) last_ns: AtomicU64,
    pub(super) robots: Mutex<BTreeSet<String>>,
}

/// The JSON summary of `sink`.
#[derive(Debug, Serialize)]
pub(super) struct SinkSummary {
    pub(super) command: &'static str,
    pub(super) received: u64,
    pub(super) expected: Option<u64>,
    pub(super) bytes: u64,
    pub(super) elapsed_s: f64,
    pub(super) rate_per_s: f64,
    pub(super) mb_per_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) invalid: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) robots: Option<usize>,
}

pub(super) fn sink(a: &SinkArgs) -> Result<()> {
    let stop = stop_on_signal()?;
    let mut zenoh_args = a.zenoh.clone();
    if zenoh_args.zenoh_config.is_none()
        && zenoh_args.connect.is_empty()
        && zenoh_args.listen.is_empty()
    {
        zenoh_args.listen = vec!["tcp/127.0.0.1:7448".to_string()];
    }
    let session = zenoh_args.open().context("opening the zenoh session")?;
    // Kept alive for the whole run: dropping a declared key expression undeclares it.
    let mut declared = Vec::with_capacity(a.declare_keys);
    for r in 0..a.declare_keys {
        let key = keys::observations(&robot_name(r, a.declare_keys))?;
        declared.push(
            session
                .declare_keyexpr(key)
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))
                .context("declaring a key expression")?,
        );
    }
    let counters = Arc::new(SinkCounters::default());
    let base = Instant::now();
    let check = a.check;
    let c = counters.clone();
    let subscriber = session
        .declare_subscriber(keys::ALL_OBSERVATIONS)
        .callback(move |sample| {
            let t = base.elapsed().as_nanos() as u64 + 1;
            let _ = c
                .first_ns
                .compare_exchange(0, t, Ordering::SeqCst, Ordering::SeqCst);
            c.last_ns.fetch_max(t, Ordering::SeqCst);
            let payload = sample.payload();
            c.bytes.fetch_add(payload.len() as u64, Ordering::Relaxed);
            if check {
                match serde_json::from_slice::<cartomatic_proto::Observation>(&payload.to_bytes()) {
                    Ok(o) => {
                        if let Ok(mut robots) = c.robots.lock()
                            && !robots.contains(&o.robot_id)
                        {
                            robots.insert(o.robot_id);
                        }
                    }
                    Err(_) => {
                        c.invalid.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            // Counted last, so that a reader seeing `received` sees everything else too.
            c.received.fetch_add(1, Ordering::SeqCst);
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("declaring the subscriber")?;
    tracing::info!(
        zid = %session.zid(),
        listen = ?zenoh_args.listen,
        connect = ?zenoh_args.connect,
        "sink ready on {}",
        keys::ALL_OBSERVATIONS
    );
    let deadline = base + Duration::from_secs_f64(a.timeout.max(0.0));
    let mut reported = (Instant::now(), 0u64);
    while !stop.load(Ordering::SeqCst) && Instant::now() < deadline {
        let received = counters.received.load(Ordering::SeqCst);
        if a.expect.is_some_and(|n| received >= n) {
            break;
        }
        if reported.0.elapsed() >= Duration::from_secs(1) {
            if received != reported.1 {
                tracing::info!(received, "progress");
            }
            reported = (Instant::now(), received);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let received = counters.received.load(Ordering::SeqCst);
    let bytes = counters.bytes.load(Ordering::SeqCst);
    let first = counters.first_ns.load(Ordering::SeqCst);
    let last = counters.last_ns.load(Ordering::SeqCst);
    let elapsed = last.saturating_sub(first) as f64 * 1e-9;
    // Rates over the span between the first and the last sample: the samples after the first.
    let (rate, mbps) = if received > 1 && elapsed > 0.0 {
        let frac = (received - 1) as f64 / received as f64;
        (
            (received - 1) as f64 / elapsed,
            bytes as f64 * frac / elapsed / 1e6,
        )
    } else {
        (0.0, 0.0)
    };
    let robots = if check {
        counters.robots.lock().ok().map(|r| r.len())
    } else {
        None
    };
    print_json(&SinkSummary {
        command: "sink",
        received,
        expected: a.expect,
        bytes,
        elapsed_s: elapsed,
        rate_per_s: rate,
        mb_per_s: mbps,
        invalid: check.then(|| counters.invalid.load(Ordering::SeqCst)),
        robots,
    })?;
    drop(subscriber);
    drop(declared);
    let _ = session.close().wait();
    if let Some(n) = a.expect
        && received < n
    {
        bail!("received {received} of the {n} samples expected");
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// poll
// ---------------------------------------------------------------------------------------------
