//! `cartomatic-loadgen metrics`: the server's Prometheus counters before and after a run.

use super::*;

/// Sums of the samples of a Prometheus text exposition, by metric name (labels summed over).
pub(super) fn parse_prometheus(text: &str) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (name, rest) = match line.find(['{', ' ']) {
            Some(i) => line.split_at(i),
            None => continue,
        };
        // Skip the labels (values may contain spaces and braces only inside quotes).
        let rest = if rest.starts_with('{') {
            let mut in_quotes = false;
            let mut escaped = false;
            let mut close = None;
            for (i, ch) in rest.char_indices() {
                match ch {
                    _ if escaped => escaped = false,
                    '\\' => escaped = true,
                    '"' => in_quotes = !in_quotes,
                    '}' if !in_quotes => {
                        close = Some(i);
                        break;
                    }
                    _ => {}
                }
            }
            match close {
                Some(i) => &rest[i + 1..],
                None => continue,
            }
        } else {
            rest
        };
        let Some(value) = rest
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<f64>().ok())
        else {
            continue;
        };
        *out.entry(name.to_string()).or_insert(0.0) += value;
    }
    out
}

/// The JSON summary of `metrics`.
#[derive(Debug, Serialize)]
pub(super) struct MetricsSummary {
    pub(super) command: &'static str,
    pub(super) name: String,
    pub(super) baseline: f64,
    #[serde(rename = "final")]
    pub(super) final_value: f64,
    pub(super) increase: f64,
    /// Scrape times (ns since the Unix epoch) of the first and the last change seen.
    pub(super) first_change_unix_ns: Option<u64>,
    pub(super) last_change_unix_ns: Option<u64>,
    /// Time between those two scrapes.
    pub(super) span_s: Option<f64>,
    /// Rise of the counter between those two scrapes divided by `span_s`.
    pub(super) rate_per_s: Option<f64>,
    pub(super) scrapes: u64,
    pub(super) scrape_errors: u64,
    pub(super) reason: &'static str,
    /// The last reading of every `cartomatic_` sample, summed over labels.
    pub(super) cartomatic: BTreeMap<String, f64>,
}

pub(super) fn metrics(a: &MetricsArgs) -> Result<()> {
    let stop = stop_on_signal()?;
    let agent = http_agent(Duration::from_secs(5));
    let start = Instant::now();
    let deadline = start + Duration::from_secs_f64(a.timeout.max(0.0));
    let stall = Duration::from_secs_f64(a.stall_secs.max(0.0));
    let interval = Duration::from_millis(a.interval_ms.max(1));
    let (mut scrapes, mut scrape_errors) = (0u64, 0u64);
    let mut baseline: Option<f64> = None;
    let mut value = 0.0;
    // (instant, unix ns, value) of the first and the last change.
    let mut first: Option<(Instant, u64, f64)> = None;
    let mut last: Option<(Instant, u64, f64)> = None;
    let mut all = BTreeMap::new();
    let mut last_error = String::new();
    let reason = loop {
        if stop.load(Ordering::SeqCst) {
            break "signal";
        }
        if Instant::now() > deadline {
            break "timeout";
        }
        let scrape = agent.get(&a.url).call().and_then(|mut r| {
            let status = r.status().as_u16();
            Ok((status, r.body_mut().read_to_string()?))
        });
        let (at, at_ns) = (Instant::now(), now_ns());
        scrapes += 1;
        match scrape {
            Ok((200, text)) => {
                let parsed = parse_prometheus(&text);
                match parsed.get(&a.name) {
                    Some(&v) => {
                        if baseline.is_none() {
                            baseline = Some(v);
                        } else if v != value {
                            if first.is_none() {
                                first = Some((at, at_ns, v));
                            }
                            last = Some((at, at_ns, v));
                        }
                        value = v;
                    }
                    None => {
                        scrape_errors += 1;
                        last_error = format!("no sample named {} in {}", a.name, a.url);
                    }
                }
                all = parsed
                    .into_iter()
                    .filter(|(k, _)| k.starts_with("cartomatic_"))
                    .collect();
            }
            Ok((status, _)) => {
                scrape_errors += 1;
                last_error = format!("HTTP {status} from {}", a.url);
            }
            Err(e) => {
                scrape_errors += 1;
                last_error = format!("{}: {e}", a.url);
            }
        }
        if let Some(b) = baseline {
            if a.until.is_some_and(|u| value >= u) {
                break "until";
            }
            if a.increase.is_some_and(|n| value - b >= n) {
                break "increase";
            }
        }
        if let Some((t, _, _)) = last
            && at.duration_since(t) >= stall
        {
            break "stalled";
        }
        std::thread::sleep(interval);
    };
    let Some(baseline) = baseline else {
        bail!("never read {} from {}: {last_error}", a.name, a.url);
    };
    let (span_s, rate) = match (first, last) {
        (Some((t1, _, v1)), Some((t2, _, v2))) if t2 > t1 => {
            let span = t2.duration_since(t1).as_secs_f64();
            (Some(span), Some((v2 - v1) / span))
        }
        _ => (None, None),
    };
    let target = a.until.or(a.increase.map(|n| baseline + n));
    print_json(&MetricsSummary {
        command: "metrics",
        name: a.name.clone(),
        baseline,
        final_value: value,
        increase: value - baseline,
        first_change_unix_ns: first.map(|f| f.1),
        last_change_unix_ns: last.map(|l| l.1),
        span_s,
        rate_per_s: rate,
        scrapes,
        scrape_errors,
        reason,
        cartomatic: all,
    })?;
    if let Some(target) = target
        && value < target
    {
        bail!("{} reached {value}, not {target} ({reason})", a.name);
    }
    Ok(())
}
