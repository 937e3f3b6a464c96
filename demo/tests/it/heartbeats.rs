//! The agents' advanced-publisher heartbeats reach the server for the whole run: Zenoh drops
//! none as "Received Data for unknown key_expr". The server's start-up re-sync replaces its
//! observations subscriber once the agents' sessions have joined; a key declaration made for
//! the first subscriber must outlive it, since the agents go on sending their heartbeats by
//! its id (before, each robot's heartbeat was dropped every 0.5 s from the re-sync on).

use cartomatic_demo::demo;
use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What Zenoh logs, kept.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl Write for Captured {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_heartbeat_is_dropped_after_the_servers_resync() {
    let log = Captured::default();
    let writer = log.clone();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new("zenoh=error"))
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .init();
    let (opts, dir) = crate::small_demo("heartbeats", 6.0);
    let d = demo::start(opts).await.unwrap();
    let report = d.finish(Duration::from_secs(10)).await.unwrap();
    assert!(report.observations_fused > 0);
    let text = String::from_utf8_lossy(&log.0.lock().unwrap()).into_owned();
    let dropped = text.matches("unknown key_expr").count();
    assert_eq!(dropped, 0, "{text}");
    std::fs::remove_dir_all(&dir).ok();
}
