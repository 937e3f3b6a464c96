//! Admission of robots' observations before the core queue (issue #16, scenario 2): one robot
//! flooding (a bug, an attacker) must not grow the server's memory without limit nor delay the
//! others.
//!
//! - **A fair share per robot.** Live observations of each robot pass a token bucket of
//!   `[ingest].robot_rate` a second with bursts of `[ingest].robot_burst` (larger than an
//!   agent's cache, so the history a restarted server fetches passes at once); past it they are
//!   dropped on Zenoh's receive thread, before decoding, counted as `rate_limited`. A normal
//!   robot (tens a second) never meets its bucket. What was dropped is still in the robot's
//!   publication cache: its status then shows a shortfall, and the loss audit fetches the cache
//!   again once the queue is short (refetches are not rate limited), so an honest robot that
//!   bursts loses nothing.
//! - **A bounded queue.** The core queue holds at most `[ingest].queue_bytes` of payloads;
//!   past it an observation is dropped, counted as `overloaded` (the same recovery applies).
//!   Statuses, admin actions and liveliness are small and never dropped.
//!
//! Each drop is counted by reason in `cartomatic_messages_rejected_total` and warned of every
//! 10 s per robot with the count; it is not written to `/rejected` (that would be the flood's
//! cost again).

use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Robot ids come from outside: a hasher seeded per process (foldhash), not a fixed one, and
/// faster than SipHash on these short keys (this runs for every observation).
pub(crate) type RobotMap<V> = HashMap<String, V, foldhash::fast::RandomState>;
use std::time::{Duration, Instant};

/// Robots with a bucket of their own; further robot ids (an open network's garbage) share one.
pub const MAX_BUCKETS: usize = 1024;

/// What [`Admission::admit`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// Queued.
    Yes,
    /// The robot is over its share.
    RateLimited,
    /// The queue is full.
    Overloaded,
}

/// A token bucket: `rate` tokens a second, at most `burst` held (full at first). The robots'
/// shares here, and the `/rejected` byte budget of the core thread.
#[derive(Debug, Clone)]
pub struct TokenBucket {
    rate: f64,
    burst: f64,
    tokens: f64,
    last: Instant,
}

impl TokenBucket {
    /// A full bucket.
    pub fn new(rate: f64, burst: f64) -> Self {
        Self {
            rate,
            burst,
            tokens: burst,
            last: Instant::now(),
        }
    }

    /// Takes `n` tokens if the bucket holds them.
    pub fn take(&mut self, n: f64) -> bool {
        let now = Instant::now();
        self.tokens =
            (self.tokens + now.duration_since(self.last).as_secs_f64() * self.rate).min(self.burst);
        self.last = now;
        if self.tokens >= n {
            self.tokens -= n;
            true
        } else {
            false
        }
    }
}

#[derive(Debug)]
struct Bucket {
    share: TokenBucket,
    dropped: u64,
    last_warn: Option<Instant>,
}

/// The limits, as configured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmissionConfig {
    /// Observations a second per robot (0: no limit).
    pub robot_rate: f64,
    /// Burst per robot.
    pub robot_burst: f64,
    /// Most payload bytes queued for the core.
    pub queue_bytes: u64,
}

impl Default for AdmissionConfig {
    fn default() -> Self {
        Self {
            robot_rate: 2_000.0,
            robot_burst: 20_000.0,
            queue_bytes: 1 << 30,
        }
    }
}

/// Per-robot buckets and the queue's byte count.
#[derive(Debug)]
pub struct Admission {
    /// [`AdmissionConfig`] in atomics (read for every observation; set once at start-up):
    /// `robot_rate` and `robot_burst` as `f64` bits.
    robot_rate: AtomicU64,
    robot_burst: AtomicU64,
    queue_bytes: AtomicU64,
    buckets: Mutex<RobotMap<Bucket>>,
    queued: AtomicU64,
    /// When a full queue was last warned of.
    last_overload_warn: Mutex<Option<Instant>>,
}

impl Default for Admission {
    /// [`AdmissionConfig::default`]'s limits.
    fn default() -> Self {
        let a = Self {
            robot_rate: AtomicU64::new(0),
            robot_burst: AtomicU64::new(0),
            queue_bytes: AtomicU64::new(0),
            buckets: Mutex::default(),
            queued: AtomicU64::new(0),
            last_overload_warn: Mutex::new(None),
        };
        a.configure(AdmissionConfig::default());
        a
    }
}

impl Admission {
    /// Sets the limits.
    pub fn configure(&self, cfg: AdmissionConfig) {
        self.robot_rate
            .store(cfg.robot_rate.to_bits(), Ordering::Relaxed);
        self.robot_burst
            .store(cfg.robot_burst.to_bits(), Ordering::Relaxed);
        self.queue_bytes.store(cfg.queue_bytes, Ordering::Relaxed);
    }

    fn config(&self) -> AdmissionConfig {
        AdmissionConfig {
            robot_rate: f64::from_bits(self.robot_rate.load(Ordering::Relaxed)),
            robot_burst: f64::from_bits(self.robot_burst.load(Ordering::Relaxed)),
            queue_bytes: self.queue_bytes.load(Ordering::Relaxed),
        }
    }

    /// Whether an observation of `robot` of `bytes` may be queued; `live` ones (not a cache
    /// refetch) pass the robot's bucket first. Admitted bytes count against the queue until
    /// [`Admission::release`].
    pub fn admit(&self, robot: &str, bytes: usize, live: bool) -> Admit {
        let cfg = self.config();
        let bytes = bytes as u64;
        if self.queued.load(Ordering::Relaxed).saturating_add(bytes) > cfg.queue_bytes {
            self.dropped(robot, "overloaded");
            return Admit::Overloaded;
        }
        if live && cfg.robot_rate > 0.0 {
            let mut buckets = self
                .buckets
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            // The robot id is copied only for a new robot (this runs for every observation).
            let key = if buckets.contains_key(robot) || buckets.len() < MAX_BUCKETS {
                robot
            } else {
                "(other)"
            };
            let b = match buckets.get_mut(key) {
                Some(b) => b,
                None => buckets.entry(key.to_owned()).or_insert(Bucket {
                    share: TokenBucket::new(cfg.robot_rate, cfg.robot_burst),
                    dropped: 0,
                    last_warn: None,
                }),
            };
            if !b.share.take(1.0) {
                b.dropped += 1;
                if b.last_warn
                    .is_none_or(|t| t.elapsed() >= Duration::from_secs(10))
                {
                    b.last_warn = Some(Instant::now());
                    tracing::warn!(
                        robot = key,
                        dropped = b.dropped,
                        "robot over its share ([ingest].robot_rate {}/s): observations dropped \
                         (still in its cache; the loss audit fetches them later)",
                        cfg.robot_rate
                    );
                }
                return Admit::RateLimited;
            }
        }
        self.queued.fetch_add(bytes, Ordering::Relaxed);
        Admit::Yes
    }

    /// `bytes` admitted earlier left the queue.
    pub fn release(&self, bytes: usize) {
        let bytes = bytes as u64;
        let _ = self
            .queued
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |q| {
                Some(q.saturating_sub(bytes))
            });
    }

    /// Payload bytes queued now.
    pub fn queued_bytes(&self) -> u64 {
        self.queued.load(Ordering::Relaxed)
    }

    fn dropped(&self, robot: &str, why: &str) {
        let mut last = self
            .last_overload_warn
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if last.is_none_or(|t| t.elapsed() >= Duration::from_secs(10)) {
            *last = Some(Instant::now());
            tracing::warn!(
                robot,
                queued_bytes = self.queued_bytes(),
                "ingest queue full ([ingest].queue_bytes): observations dropped ({why}); the \
                 loss audit fetches them from the caches later"
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_past_its_burst_is_limited_and_the_others_are_not() {
        let a = Admission::default();
        a.configure(AdmissionConfig {
            robot_rate: 1.0,
            robot_burst: 5.0,
            queue_bytes: 1 << 20,
        });
        for _ in 0..5 {
            assert_eq!(a.admit("r1", 10, true), Admit::Yes);
        }
        assert_eq!(a.admit("r1", 10, true), Admit::RateLimited);
        assert_eq!(a.admit("r1", 10, false), Admit::Yes, "a refetch passes");
        assert_eq!(a.admit("r2", 10, true), Admit::Yes, "r2 has its own share");
        assert_eq!(a.queued_bytes(), 70);
        a.release(70);
        assert_eq!(a.queued_bytes(), 0);
    }

    #[test]
    fn the_default_limits_are_the_documented_ones() {
        let a = Admission::default();
        assert_eq!(a.config(), AdmissionConfig::default());
        assert_eq!(a.admit("r1", 1 << 20, true), Admit::Yes);
    }

    #[test]
    fn the_queue_is_bounded_in_bytes() {
        let a = Admission::default();
        a.configure(AdmissionConfig {
            robot_rate: 0.0,
            robot_burst: 0.0,
            queue_bytes: 100,
        });
        assert_eq!(a.admit("r1", 60, true), Admit::Yes);
        assert_eq!(a.admit("r2", 60, false), Admit::Overloaded);
        a.release(60);
        assert_eq!(a.admit("r2", 60, false), Admit::Yes);
    }
}
