//! The live view: a Foxglove WebSocket server on an episode's [`Topics`] context, and the
//! clock that holds the episode to real time (or a multiple of it) so that a user watching
//! in the Foxglove app sees the robot walk at its own pace.
//!
//! The episode starts once a client has subscribed to a topic: the Foxglove app takes a
//! few seconds to connect, and a message logged before a subscription reaches nobody (the
//! server keeps no history). Ctrl-C (SIGINT) sets a flag that the wait and the clock
//! check, so that the episode stops between two steps and the server closes its
//! connections; a second Ctrl-C exits at once.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{WebSocketServer, WebSocketServerHandle};

use crate::recording::scene::time_ns;
use crate::recording::Topics;

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("cannot serve the live view on {addr}: {source}")]
    Start {
        addr: SocketAddr,
        source: foxglove::FoxgloveError,
    },
    #[error("interrupted (Ctrl-C): the live view was stopped")]
    Interrupted,
    #[error("cannot watch for Ctrl-C: {0}")]
    Signal(std::io::Error),
}

/// Longest sleep between two checks of the Ctrl-C flag.
const POLL: Duration = Duration::from_millis(20);
/// How long the server stays up after the episode: stopping drops the messages still
/// queued for a client, the last frames of the episode (a fall, say).
const LINGER: Duration = Duration::from_millis(250);

/// Set by the first Ctrl-C once [`interrupt_flag`] has installed the handler.
static INTERRUPTED: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Installs the Ctrl-C handler (once per process) and returns its flag. The handler runs
/// on a thread of its own with a one-thread tokio runtime (tokio is there for the
/// WebSocket server already, with its signal support).
fn interrupt_flag() -> Result<Arc<AtomicBool>, LiveError> {
    if let Some(flag) = INTERRUPTED.get() {
        return Ok(flag.clone());
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(LiveError::Signal)?;
    let flag = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handler_flag = flag.clone();
    std::thread::Builder::new()
        .name("ctrl-c".into())
        .spawn(move || {
            runtime.block_on(async move {
                // Register before reporting ready, so that no Ctrl-C is missed in between.
                let mut first = true;
                loop {
                    let signal = tokio::signal::ctrl_c();
                    if first {
                        ready_tx.send(()).ok();
                        first = false;
                    }
                    if signal.await.is_err() {
                        return;
                    }
                    if handler_flag.swap(true, Ordering::SeqCst) {
                        eprintln!("interrupted again: exiting");
                        std::process::exit(130);
                    }
                    eprintln!(
                        "interrupted: stopping the live episode (Ctrl-C again exits at once)"
                    );
                }
            })
        })
        .map_err(LiveError::Signal)?;
    ready_rx.recv().ok();
    Ok(INTERRUPTED.get_or_init(|| flag).clone())
}

/// Notes the first subscription of any client.
struct FirstSubscription(Arc<AtomicBool>);

impl ServerListener for FirstSubscription {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// A running live view.
pub struct LiveView {
    server: WebSocketServerHandle,
    addr: SocketAddr,
    subscribed: Arc<AtomicBool>,
    interrupted: Arc<AtomicBool>,
    /// Simulated seconds per wall-clock second.
    speed: f64,
    /// Wall-clock time of the episode's reset.
    start: Option<Instant>,
}

impl LiveView {
    /// Serves every topic of `topics` on `addr` (port 0: any free port, see
    /// [`LiveView::addr`]); the episode will run `speed` times faster than real time.
    pub fn start(topics: &Topics, addr: SocketAddr, speed: f64) -> Result<LiveView, LiveError> {
        let interrupted = interrupt_flag()?;
        let subscribed = Arc::new(AtomicBool::new(false));
        let server = WebSocketServer::new()
            .name("naohrl")
            .bind(addr.ip().to_string(), addr.port())
            .capabilities([Capability::Time])
            .listener(Arc::new(FirstSubscription(subscribed.clone())))
            .context(topics.context())
            .start_blocking()
            .map_err(|source| LiveError::Start { addr, source })?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(LiveView {
            server,
            addr,
            subscribed,
            interrupted,
            speed,
            start: None,
        })
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    fn check_interrupt(&self) -> Result<(), LiveError> {
        if self.interrupted.load(Ordering::SeqCst) {
            Err(LiveError::Interrupted)
        } else {
            Ok(())
        }
    }

    /// Blocks until a client has subscribed to a topic (or Ctrl-C).
    pub fn wait_for_client(&self) -> Result<(), LiveError> {
        while !self.subscribed.load(Ordering::SeqCst) {
            self.check_interrupt()?;
            std::thread::sleep(POLL);
        }
        Ok(())
    }

    /// Restarts the clock: the next [`LiveView::pace`] (an episode's reset) starts it anew.
    pub fn restart_clock(&mut self) {
        self.start = None;
    }

    /// Sleeps until the wall clock catches up with simulated time `time_s` (the first call,
    /// at the reset, starts the clock), then tells the clients the time.
    pub fn pace(&mut self, time_s: f64) -> Result<(), LiveError> {
        let start = *self.start.get_or_insert_with(Instant::now);
        let due = start + Duration::from_secs_f64((time_s / self.speed).max(0.0));
        loop {
            self.check_interrupt()?;
            let now = Instant::now();
            if now >= due {
                break;
            }
            std::thread::sleep((due - now).min(POLL));
        }
        self.server.broadcast_time(time_ns(time_s));
        Ok(())
    }

    /// Closes every connection and stops the server (after [`LINGER`], unless
    /// interrupted).
    pub fn stop(self) {
        if !self.interrupted.load(Ordering::SeqCst) {
            std::thread::sleep(LINGER);
        }
        self.server.stop().wait_blocking();
    }
}
