//! `cartomatic-loadgen poll`: `GET /api/v1/objects` latency while the load runs.

use super::*;

/// The JSON summary of `poll`.
#[derive(Debug, Serialize)]
pub(super) struct PollSummary {
    pub(super) command: &'static str,
    pub(super) url: String,
    pub(super) requests: u64,
    pub(super) errors: u64,
    pub(super) elapsed_s: f64,
    pub(super) p50_ms: Option<f64>,
    pub(super) p90_ms: Option<f64>,
    pub(super) p99_ms: Option<f64>,
    pub(super) max_ms: Option<f64>,
    pub(super) mean_ms: Option<f64>,
    pub(super) last_status: Option<u16>,
    pub(super) last_bytes: Option<usize>,
    /// Length of the `objects` array of the last successful answer.
    pub(super) last_objects: Option<usize>,
    pub(super) last_error: Option<String>,
    /// The ten slowest answers: `[seconds from the start, ms]`, slowest first (to see whether
    /// the tail is periodic).
    pub(super) slowest: Vec<[f64; 2]>,
}

/// The `q` quantile of sorted `v` (nearest rank).
pub(super) fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = (q * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted.get(rank.min(sorted.len()) - 1).copied()
}

/// Waits for `path` to exist, or for `stop`, up to `timeout`.
pub(super) fn wait_for_file(path: &Path, timeout: Duration, stop: &AtomicBool) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while !path.exists() {
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("{} did not appear within {timeout:?}", path.display());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

pub(super) fn http_agent(timeout: Duration) -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(timeout))
        .build()
        .into()
}

pub(super) fn poll(a: &PollArgs) -> Result<()> {
    let stop = stop_on_signal()?;
    if let Some(path) = &a.start_file {
        wait_for_file(
            path,
            Duration::from_secs_f64(a.start_timeout.max(0.0)),
            &stop,
        )?;
    }
    let agent = http_agent(Duration::from_millis(a.request_timeout_ms.max(1)));
    let interval = Duration::from_millis(a.interval_ms);
    let start = Instant::now();
    let end = a
        .duration
        .map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let (mut requests, mut errors) = (0u64, 0u64);
    // The body goes into a buffer kept from one request to the next (sized from
    // Content-Length), so that the measured time is the server's answer and its transfer, not
    // this client growing, zeroing and faulting in a fresh 2 MB vector each time.
    let mut body = Vec::new();
    // `[seconds from the start, ms]` of each successful answer.
    let mut timeline: Vec<[f64; 2]> = Vec::new();
    let mut last_ok: Option<Vec<u8>> = None;
    let mut last_status = None;
    let mut last_error = None;
    let mut next = start;
    while !stop.load(Ordering::SeqCst) && end.is_none_or(|e| Instant::now() < e) {
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        next += interval;
        let t = Instant::now();
        requests += 1;
        body.clear();
        let outcome = agent.get(&a.url).call().and_then(|mut r| {
            let status = r.status().as_u16();
            if let Some(n) = r.body().content_length() {
                body.reserve(usize::try_from(n).unwrap_or(0).min(1 << 30));
            }
            r.body_mut()
                .with_config()
                .limit(1 << 30)
                .reader()
                .read_to_end(&mut body)?;
            Ok(status)
        });
        let ms = t.elapsed().as_secs_f64() * 1e3;
        match outcome {
            Ok(status) => {
                last_status = Some(status);
                if (200..300).contains(&status) {
                    timeline.push([(t - start).as_secs_f64(), ms]);
                    // Keeps this answer; the buffer of the one before takes the next.
                    std::mem::swap(&mut body, last_ok.get_or_insert_with(Vec::new));
                } else {
                    errors += 1;
                    last_error = Some(format!("HTTP {status}"));
                }
            }
            Err(e) => {
                errors += 1;
                last_error = Some(e.to_string());
            }
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let mut latencies: Vec<f64> = timeline.iter().map(|&[_, ms]| ms).collect();
    let mean =
        (!latencies.is_empty()).then(|| latencies.iter().sum::<f64>() / latencies.len() as f64);
    latencies.sort_by(f64::total_cmp);
    timeline.sort_by(|a, b| b[1].total_cmp(&a[1]));
    timeline.truncate(10);
    let last_objects = last_ok.as_ref().and_then(|b| {
        serde_json::from_slice::<serde_json::Value>(b)
            .ok()?
            .get("objects")?
            .as_array()
            .map(Vec::len)
    });
    print_json(&PollSummary {
        command: "poll",
        url: a.url.clone(),
        requests,
        errors,
        elapsed_s: elapsed,
        p50_ms: quantile(&latencies, 0.5),
        p90_ms: quantile(&latencies, 0.9),
        p99_ms: quantile(&latencies, 0.99),
        max_ms: latencies.last().copied(),
        mean_ms: mean,
        last_status,
        last_bytes: last_ok.as_ref().map(Vec::len),
        last_objects,
        last_error,
        slowest: timeline,
    })
}

// ---------------------------------------------------------------------------------------------
// metrics
// ---------------------------------------------------------------------------------------------
