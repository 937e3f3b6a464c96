//! Simulated agents on one clock with the server and whoever scores the run: a run that
//! repeats exactly.
//!
//! A real-time demo does not repeat once the robots follow the server's look requests: which
//! list a robot has at which frame depends on the machine's timing, and one different choice
//! changes the rest of the run. In lockstep, time is the frame count, as with ROS's
//! `use_sim_time`, and a conductor (the demo, `cartomatic_demo::demo`) moves it on:
//!
//! 1. once a simulated second, it has the server put out its look requests and waits until
//!    every following agent has received them ([`Lockstep::watch`], [`Lockstep::received`]);
//! 2. it grants frame `k` to every agent ([`Lockstep::grant`]), which render and process it
//!    in parallel;
//! 3. it gives each agent its turn, robot 0 first ([`Lockstep::give_turn`]): the agent
//!    publishes its observations, its status report once a simulated
//!    [`crate::node::AgentConfig::status_period`], chooses its next goal and says it is done
//!    ([`Lockstep::publish_turn`], [`Lockstep::done`]); the conductor waits until the server
//!    has applied all it published before the next robot's turn;
//! 4. then frame `k + 1`.
//!
//! Nothing is dropped (the agents are unpaced) and the server applies the same messages in
//! the same order in every run. Stamps count from one epoch shared by all agents
//! ([`Lockstep::epoch_ns`]). The Zenoh sessions, the server and its outputs are the real ones.
//!
//! Every wait has a limit ([`Lockstep::new`]'s `timeout`): an agent that died, or a message
//! that never came, does not hang the run; it is counted ([`Lockstep::timeouts`]), and a run
//! with a timeout may not repeat.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

/// The shared clock of a lockstep run (see the module's documentation).
#[derive(Debug)]
pub struct Lockstep {
    epoch_ns: u64,
    timeout: Duration,
    state: Mutex<State>,
    changed: Condvar,
    timeouts: AtomicU64,
}

#[derive(Debug)]
struct State {
    /// The frame granted (`None` before the first).
    frame: Option<u64>,
    /// Each following agent's count of look-request messages received.
    received: Vec<Option<Arc<AtomicU64>>>,
    /// The robot whose turn it is to publish the granted frame.
    turn: Option<usize>,
    /// The robots done with the granted frame.
    done: Vec<bool>,
    /// Observations each robot had published when it was last done.
    published: Vec<u64>,
    /// The stamp of each robot's latest status report.
    status_ns: Vec<Option<u64>>,
    /// Robots that have left the run.
    gone: Vec<bool>,
    /// The run is over: nobody waits any more.
    stopped: bool,
}

impl Lockstep {
    /// A clock for `robots` agents whose stamps count from `epoch_ns`; no wait lasts longer
    /// than `timeout`.
    pub fn new(robots: usize, epoch_ns: u64, timeout: Duration) -> Self {
        Self {
            epoch_ns,
            timeout,
            state: Mutex::new(State {
                frame: None,
                received: vec![None; robots],
                turn: None,
                done: vec![false; robots],
                published: vec![0; robots],
                status_ns: vec![None; robots],
                gone: vec![false; robots],
                stopped: false,
            }),
            changed: Condvar::new(),
            timeouts: AtomicU64::new(0),
        }
    }

    /// The agents' common epoch: frame `k`'s stamp is this plus `k / rate` s.
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// How long a wait may last.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Waits, at most the timeout, until `ready` holds of the state; whether it did.
    fn wait_for(&self, ready: impl Fn(&State) -> bool) -> bool {
        let deadline = Instant::now() + self.timeout;
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        while !ready(&s) && !s.stopped {
            let Some(left) = deadline.checked_duration_since(Instant::now()) else {
                self.timeouts.fetch_add(1, Ordering::Relaxed);
                return false;
            };
            s = self
                .changed
                .wait_timeout(s, left)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        !s.stopped
    }

    // The conductor's side.

    /// Lets every agent process frame `k`.
    pub fn grant(&self, k: u64) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.frame = Some(k);
        s.turn = None;
        s.done.fill(false);
        drop(s);
        self.changed.notify_all();
    }

    /// Each following agent's count of look-request messages received (`None`: robot `r`
    /// follows none, or has not started).
    pub fn received(&self) -> Vec<Option<u64>> {
        let s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.received
            .iter()
            .map(|c| c.as_ref().map(|c| c.load(Ordering::Acquire)))
            .collect()
    }

    /// Gives robot `r` its turn to publish the granted frame.
    pub fn give_turn(&self, r: usize) {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .turn = Some(r);
        self.changed.notify_all();
    }

    /// Waits until robot `r` is done with the granted frame, or has left; whether it was.
    pub fn wait_done(&self, r: usize) -> bool {
        self.wait_for(|s| {
            s.done.get(r).copied().unwrap_or(true) || s.gone.get(r).copied().unwrap_or(true)
        })
    }

    /// Observations each agent has published so far.
    pub fn published(&self) -> Vec<u64> {
        let s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.published.clone()
    }

    /// The stamp of each agent's latest status report.
    pub fn status_stamps(&self) -> Vec<Option<u64>> {
        let s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.status_ns.clone()
    }

    /// Ends the run: every wait returns now, and later ones at once.
    pub fn stop(&self) {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .stopped = true;
        self.changed.notify_all();
    }

    /// Waits that ran out.
    pub fn timeouts(&self) -> u64 {
        self.timeouts.load(Ordering::Relaxed)
    }

    /// Counts a wait of the conductor's own that ran out.
    pub fn count_timeout(&self) {
        self.timeouts.fetch_add(1, Ordering::Relaxed);
    }

    // The agents' side.

    /// Robot `r` follows look requests and counts those it receives in `received`.
    pub fn watch(&self, r: usize, received: Arc<AtomicU64>) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(slot) = s.received.get_mut(r) {
            *slot = Some(received);
        }
    }

    /// Waits until frame `k` is granted; whether it was (not: the run is over, or the wait
    /// ran out).
    pub fn begin(&self, k: u64) -> bool {
        self.wait_for(|s| s.frame.is_some_and(|f| f >= k))
    }

    /// Waits until it is robot `r`'s turn to publish frame `k`; whether it is.
    pub fn publish_turn(&self, r: usize, k: u64) -> bool {
        self.wait_for(|s| s.frame == Some(k) && s.turn == Some(r))
    }

    /// Robot `r` is done with frame `k`, having published `published` observations in all,
    /// and, if it sent one, a status report stamped `status_ns`.
    pub fn done(&self, r: usize, k: u64, published: u64, status_ns: Option<u64>) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(p) = s.published.get_mut(r) {
            *p = published;
        }
        if let Some(st) = status_ns
            && let Some(slot) = s.status_ns.get_mut(r)
        {
            *slot = Some(st);
        }
        if s.frame == Some(k)
            && let Some(d) = s.done.get_mut(r)
        {
            *d = true;
        }
        drop(s);
        self.changed.notify_all();
    }

    /// Robot `r` will publish nothing more (its source ended, it stopped or failed): its
    /// turns pass by at once.
    pub fn leave(&self, r: usize) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(g) = s.gone.get_mut(r) {
            *g = true;
        }
        drop(s);
        self.changed.notify_all();
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// Two agents on threads, each frame processed in any order, published in turn: the
    /// publications come out robot 0 then robot 1, frame after frame, whatever the threads'
    /// timing.
    #[test]
    fn turns_come_in_the_robots_order_frame_after_frame() {
        let clock = Arc::new(Lockstep::new(2, 0, Duration::from_secs(10)));
        let log = Arc::new(Mutex::new(Vec::new()));
        let agents: Vec<_> = (0..2)
            .map(|r| {
                let (clock, log) = (Arc::clone(&clock), Arc::clone(&log));
                std::thread::spawn(move || {
                    for k in 0..5u64 {
                        assert!(clock.begin(k));
                        // Robot 0 is the slow one: without turns it would publish second.
                        std::thread::sleep(Duration::from_millis(if r == 0 { 5 } else { 0 }));
                        assert!(clock.publish_turn(r, k));
                        log.lock().expect("log").push((k, r));
                        clock.done(r, k, k + 1, (r == 1).then_some(k));
                    }
                })
            })
            .collect();
        for k in 0..5u64 {
            clock.grant(k);
            for r in 0..2 {
                clock.give_turn(r);
                assert!(clock.wait_done(r));
            }
            assert_eq!(clock.published(), vec![k + 1, k + 1]);
            assert_eq!(clock.status_stamps(), vec![None, Some(k)]);
        }
        for a in agents {
            a.join().expect("agent thread");
        }
        let want: Vec<(u64, usize)> = (0..5).flat_map(|k| [(k, 0), (k, 1)]).collect();
        assert_eq!(*log.lock().expect("log"), want);
        assert_eq!(clock.timeouts(), 0);
    }

    /// A robot that left is done at once; a wait nobody answers runs out and is counted; a
    /// stopped clock lets everyone go.
    #[test]
    fn a_robot_that_left_does_not_hold_the_run_and_waits_end() {
        let clock = Lockstep::new(2, 7, Duration::from_millis(50));
        assert_eq!(clock.epoch_ns(), 7);
        clock.leave(1);
        clock.grant(0);
        clock.give_turn(1);
        assert!(clock.wait_done(1), "robot 1 has left");
        clock.give_turn(0);
        assert!(!clock.wait_done(0), "robot 0 never answers");
        assert_eq!(clock.timeouts(), 1);
        assert!(!clock.publish_turn(0, 3), "frame 3 is not granted");
        assert_eq!(clock.timeouts(), 2);
        clock.stop();
        assert!(!clock.begin(1));
        assert!(!clock.wait_done(0));
        assert_eq!(
            clock.timeouts(),
            2,
            "a stopped clock's waits do not run out"
        );
    }

    /// The conductor sees what each following agent has received.
    #[test]
    fn the_followers_counts_are_watched() {
        let clock = Lockstep::new(2, 0, Duration::from_secs(1));
        let n = Arc::new(AtomicU64::new(3));
        clock.watch(1, Arc::clone(&n));
        assert_eq!(clock.received(), vec![None, Some(3)]);
        n.fetch_add(1, Ordering::AcqRel);
        assert_eq!(clock.received(), vec![None, Some(4)]);
    }
}
