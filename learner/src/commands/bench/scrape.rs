//! What watching costs (`learner bench ingest --scrape-hz N`): a scraper fetching `/metrics`
//! beside the ingest rounds, and the CPU one scrape takes, measured alone.
//!
//! The rounds with and without a scraper spread by a few per cent from round to round, so
//! their ratio cannot show a cost of 1%. One scrape's CPU time can be measured to a
//! microsecond, and scraping cannot take from the loop more than the CPU it uses (the
//! status it reads is copied under its lock, which the loop holds only to replace it), so
//! the rate times that CPU bounds the share of a core scraping takes.

use super::service::bench_hub;
use crate::hub::LearnerHub;
use crate::stats::median;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Rounds of back-to-back scrapes, and scrapes per round, in [`cost`].
const ROUNDS: usize = 5;
const SCRAPES_PER_ROUND: usize = 1000;

/// Serves `hub`'s metrics and dashboard over HTTP on a free loopback port, on the current
/// runtime, until it ends; the address.
pub(super) async fn serve_metrics(hub: Arc<LearnerHub>) -> anyhow::Result<SocketAddr> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let address = listener.local_addr()?;
    let router = crate::http::router(hub, None);
    tokio::spawn(ltlzero::transport::http::serve(listener, router, None, std::future::pending()));
    Ok(address)
}

/// Fetches `/metrics` from `address` `hz` times a second until `stop`; returns how often.
pub(super) fn scrape(address: SocketAddr, hz: f64, stop: &AtomicBool) -> anyhow::Result<u64> {
    let mut scrapes = 0;
    while !stop.load(Ordering::Relaxed) {
        fetch(address)?;
        scrapes += 1;
        std::thread::sleep(Duration::from_secs_f64(1.0 / hz));
    }
    Ok(scrapes)
}

/// One `GET /metrics` on a new connection, as Prometheus makes it; the answer's size.
fn fetch(address: SocketAddr) -> anyhow::Result<usize> {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(address)?;
    stream.write_all(b"GET /metrics HTTP/1.1\r\nhost: bench\r\nconnection: close\r\n\r\n")?;
    let mut answer = Vec::new();
    stream.read_to_end(&mut answer)?;
    anyhow::ensure!(
        answer.starts_with(b"HTTP/1.1 200"),
        "/metrics answered {:?}",
        String::from_utf8_lossy(&answer[..answer.len().min(40)])
    );
    Ok(answer.len())
}

/// Prints the CPU one scrape takes with one experiment served (idle: nothing else runs),
/// and what that is at `hz` scrapes a second and at Prometheus's default rate.
pub(super) fn cost(case: &ltlzero::world::Case, settings: &[(String, String)], hz: f64) -> anyhow::Result<()> {
    let (hub, _id, dir) = bench_hub(case, settings)?;
    let runtime = tokio::runtime::Runtime::new()?;
    let address = runtime.block_on(serve_metrics(hub.clone()))?;
    for _ in 0..SCRAPES_PER_ROUND / 10 {
        fetch(address)?;
    }
    let (mut cpu, mut wall, mut bytes) = (Vec::new(), Vec::new(), 0);
    for _ in 0..ROUNDS {
        let (cpu_before, started) = (process_cpu_seconds()?, Instant::now());
        for _ in 0..SCRAPES_PER_ROUND {
            bytes = fetch(address)?;
        }
        wall.push(started.elapsed().as_secs_f64() / SCRAPES_PER_ROUND as f64);
        cpu.push((process_cpu_seconds()? - cpu_before) / SCRAPES_PER_ROUND as f64);
    }
    hub.shutdown();
    let _ = std::fs::remove_dir_all(&dir);
    let (cpu, wall) = (median(&cpu), median(&wall));
    println!(
        "one scrape of /metrics ({bytes} bytes, one experiment): median {:.0} µs wall, {:.0} µs of CPU \
         (the handler, HTTP and this client together; medians of {ROUNDS} rounds of {SCRAPES_PER_ROUND})",
        wall * 1e6,
        cpu * 1e6
    );
    println!(
        "scraping {hz} times a second uses at most {:.3}% of one core, a bound on what it takes from the loop; \
         every 15 s (Prometheus's default), {:.5}%",
        hz * cpu * 100.0,
        cpu / 15.0 * 100.0
    );
    Ok(())
}

/// The CPU seconds (user and system) this process has used so far.
fn process_cpu_seconds() -> anyhow::Result<f64> {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::uninit();
    // SAFETY: getrusage fills in the struct it is handed and touches nothing else.
    let status = unsafe { libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()) };
    anyhow::ensure!(status == 0, "getrusage failed: {}", std::io::Error::last_os_error());
    // SAFETY: getrusage succeeded, so it wrote the whole struct.
    let usage = unsafe { usage.assume_init() };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    Ok(seconds(usage.ru_utime) + seconds(usage.ru_stime))
}
