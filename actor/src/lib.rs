//! The actor: plays MCTS episodes of a learner's experiment and sends them back.
//!
//! [`Cli`] is the raw flags; `play` is one session (join, play until the experiment ends
//! or the link fails); [`run`] reconnects with growing, jittered backoff and a fresh run
//! id, so that an actor outlives a learner restart. The `actor` binary is this library's
//! command line; `learner train --actors N` runs the same code in copies of itself, so
//! that local actors always match the learner's version.

mod play;
mod telemetry;

/// The allocator of both binaries (the learner links this library, and runs its local
/// actors as copies of itself). candle allocates and frees a buffer for every tensor
/// operation: in a profile of a single-process training run on a craft world, glibc's
/// malloc and free took 13% of the time, and with mimalloc the craft cases train in 9–17%
/// less time (README, "Raw speed").
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use clap::{Args, Parser, Subcommand};
use ltlzero::transport::LinkError;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Plays Monte-Carlo tree search episodes on a case's product MDP for a learner: the
/// learner hands out starts and weights, the actor sends back each episode (states,
/// per-step search policies, the LTLf reward) with the search statistics it gained.
#[derive(Parser, Debug)]
#[command(name = "actor", version, about, long_about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Join a learner's experiment and play episodes until told to stop.
    ///
    /// Over gRPC (another machine, or this one) with --learner, or over shared memory
    /// with --local (the machine of a `learner serve` or `learner train`). Without
    /// --experiment the actor joins any running experiment (over shared memory the newest
    /// it finds), and after it ends waits for the next one.
    ///
    /// Example: LTLZERO_TOKEN=$(cat token) actor run --learner https://learner:50051 --tls-ca ca.pem
    Run(RunArgs),
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The learner's gRPC URL (https:// with TLS).
    #[arg(long, conflicts_with = "local", required_unless_present = "local")]
    pub learner: Option<String>,
    /// Talk to a learner on this machine over shared memory.
    #[arg(long)]
    pub local: bool,
    /// The experiment to join (default: any running one).
    #[arg(long)]
    pub experiment: Option<String>,
    /// Bearer token (also from LTLZERO_TOKEN).
    #[arg(long, env = "LTLZERO_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// CA certificate (PEM) that signed the learner's certificate.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// The name the learner's certificate is for, if not the URL's host.
    #[arg(long)]
    pub tls_domain: Option<String>,
    /// Exit once the joined experiment ends, instead of waiting for the next.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Append a line `<experiment id> <actor run id> <sequence>` to FILE for every episode
    /// the learner acknowledged while the experiment ran (it logs an episode before it
    /// acknowledges it), for audits such as `learner bench chaos`.
    #[arg(long, value_name = "FILE")]
    pub acknowledged: Option<PathBuf>,
    /// Serve Prometheus metrics at /metrics (episodes, search steps, network evaluations,
    /// reconnects, weights version) here, e.g. 0.0.0.0:9465; off by default.
    #[arg(long, value_name = "ADDR")]
    pub http_listen: Option<String>,
}

/// Sets `RAYON_NUM_THREADS`, when it is unset, to `threads` or else the count candle would
/// choose: candle otherwise counts the cores again at every matrix product (a tenth of
/// the learner loop's evaluation time went to reading /proc/cpuinfo). The first call in
/// both binaries' `main`, before any thread exists.
pub fn settle_thread_count(threads: Option<usize>) {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let threads = threads.unwrap_or_else(ltlzero::network::cpu_threads);
        // SAFETY: called first in `main`, while the process has a single thread.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", threads.to_string()) };
        THREADS_CHOSEN_HERE.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

static THREADS_CHOSEN_HERE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether `RAYON_NUM_THREADS` is [`settle_thread_count`]'s choice rather than the
/// user's: a child process should then make its own.
pub fn thread_count_chosen_here() -> bool {
    THREADS_CHOSEN_HERE.load(std::sync::atomic::Ordering::Relaxed)
}

/// Logs to stderr (coloured only on a terminal) at RUST_LOG's level, `default_level` without it:
/// the setup of both binaries.
pub fn init_logging(default_level: &str) {
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level)),
        )
        .init();
}

/// Set by SIGTERM or SIGINT: the actor leaves its session at the next move and exits, so
/// that its shared-memory node and channels go with it (a killed actor leaves them for the
/// learner to clean up) and its learner sees it leave at once.
static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_stop_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether SIGTERM or SIGINT has asked this actor to stop.
pub(crate) fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Sleeps for `duration`, or less if a stop is requested.
fn pause(duration: Duration) {
    let until = std::time::Instant::now() + duration;
    while !stop_requested() && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50).min(until.saturating_duration_since(std::time::Instant::now())));
    }
}

/// Plays episodes until the experiment ends (with --exit-when-done or --experiment), or until
/// SIGTERM or SIGINT, or forever.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, on_stop_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGINT, on_stop_signal as *const () as libc::sighandler_t);
    }
    let target = play::Target::from_args(args)?;
    if let Some(address) = &args.http_listen {
        let bound = telemetry::serve(address, None)?;
        tracing::info!(address = %bound, "serving metrics");
    }
    let mut audit = match &args.acknowledged {
        Some(path) => Some(play::AckAudit::open(path)?),
        None => None,
    };
    const FIRST_BACKOFF: Duration = Duration::from_millis(200);
    const MAX_BACKOFF: Duration = Duration::from_secs(10);
    let mut backoff = FIRST_BACKOFF;
    let mut sessions = 0u64;
    loop {
        if stop_requested() {
            tracing::info!("stopping on a signal");
            return Ok(());
        }
        let run_id = format!("a{:016x}", rand::random::<u64>());
        if sessions > 0 {
            telemetry::INSTRUMENTS.reconnects.inc();
        }
        sessions += 1;
        let began = std::time::Instant::now();
        let ended = play::session(&target, &run_id, audit.as_mut());
        // A session that lasted had reached the learner: the next failure starts afresh.
        if began.elapsed() > MAX_BACKOFF {
            backoff = FIRST_BACKOFF;
        }
        match ended {
            Ok(()) if args.exit_when_done || args.experiment.is_some() || stop_requested() => return Ok(()),
            Ok(()) => {
                backoff = FIRST_BACKOFF;
                tracing::info!("the experiment ended; waiting for the next one");
                pause(Duration::from_secs(1));
            }
            Err(LinkError::Refused(reason)) => anyhow::bail!("the learner refused this actor: {reason}"),
            // Joined too late, as a local actor of a short `learner train` run may: done.
            Err(LinkError::Ended(reason)) if args.exit_when_done || args.experiment.is_some() => {
                tracing::info!(%reason, "nothing to play");
                return Ok(());
            }
            Err(LinkError::Ended(reason)) => {
                tracing::info!(%reason, "waiting for the next experiment");
                pause(Duration::from_secs(1));
            }
            Err(LinkError::NoExperiment(reason)) if args.exit_when_done => anyhow::bail!("{reason}"),
            Err(LinkError::NoExperiment(reason)) => {
                tracing::info!(%reason, "waiting for an experiment");
                pause(Duration::from_secs(1));
            }
            Err(e) => {
                // Growing backoff with jitter, so that many actors do not return at once.
                let pause = backoff.mul_f64(0.5 + rand::random::<f64>());
                tracing::warn!(error = %e, retry_in = format!("{:.1} s", pause.as_secs_f64()), "learner unavailable");
                self::pause(pause);
                backoff = (backoff * 2).min(MAX_BACKOFF);
            }
        }
    }
}
