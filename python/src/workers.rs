//! The vector env's threads: the calling thread and `threads - 1` workers that live as
//! long as the vector env (no pool hand-over or thread start per step). A step posts its
//! work and every thread claims environments one at a time until none is left, so the
//! caller steps a late worker's share itself (a worker parked, or descheduled on a busy
//! machine). Waiting threads spin briefly, then yield, then park: between two steps from
//! Python there are a few microseconds, less than a parked thread takes to come back.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

use naohrl::task::ACTION_DIM;
use pyo3::PyResult;

use crate::core::{EnvCore, Outcome};

/// Waiting: spin this long (a worker finishing at about the same time as the caller)...
const SPIN: Duration = Duration::from_micros(3);
/// ...then yield (letting another thread on a shared core run) up to this, then park.
const YIELD: Duration = Duration::from_micros(50);

/// Waits until `done()`, spinning, then yielding, then parking (whoever makes it true
/// unparks this thread; an unpark before the park makes it return at once).
fn wait_until(done: impl Fn() -> bool) {
    let start = Instant::now();
    while !done() {
        let waited = start.elapsed();
        if waited < SPIN {
            std::hint::spin_loop();
        } else if waited < YIELD {
            thread::yield_now();
        } else {
            thread::park();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while stepping is resumed in the caller; the environment stays usable as the
    // panic left it, as with one thread.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// What every environment does.
pub enum Work {
    Reset(Vec<u64>),
    /// Environment i steps with its row of `actions`, or resets with `seeds[i]` if given.
    Step {
        actions: Vec<f64>,
        seeds: Vec<Option<u64>>,
    },
}

impl Work {
    fn len(&self) -> usize {
        match self {
            Work::Reset(seeds) => seeds.len(),
            Work::Step { seeds, .. } => seeds.len(),
        }
    }

    fn run(&self, i: usize, core: &mut EnvCore) -> PyResult<Outcome> {
        match self {
            Work::Reset(seeds) => Ok(core.reset(seeds[i])),
            Work::Step { actions, seeds } => match seeds[i] {
                Some(seed) => Ok(core.reset(seed)),
                None => core.step(&actions[i * ACTION_DIM..(i + 1) * ACTION_DIM]),
            },
        }
    }
}

/// One step's (or reset's) work, shared by the threads that help with it.
struct Job {
    work: Work,
    /// The next environment to claim.
    next: AtomicUsize,
    /// Environments not yet finished.
    remaining: AtomicUsize,
    results: Vec<Mutex<Option<thread::Result<PyResult<Outcome>>>>>,
    caller: Thread,
}

impl Job {
    /// Claims and runs environments until none is left.
    fn help(&self, cores: &[Mutex<EnvCore>]) {
        loop {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            if i >= cores.len() {
                return;
            }
            let result = catch_unwind(AssertUnwindSafe(|| self.work.run(i, &mut lock(&cores[i]))));
            *lock(&self.results[i]) = Some(result);
            if self.remaining.fetch_sub(1, Ordering::AcqRel) == 1 {
                self.caller.unpark();
            }
        }
    }
}

struct Shared {
    cores: Vec<Mutex<EnvCore>>,
    job: Mutex<Option<Arc<Job>>>,
    /// Bumped for every job (and to stop): what workers wait on.
    generation: AtomicU64,
    stop: AtomicBool,
}

pub struct Pool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl Pool {
    /// `cores` stepped by the caller and `threads - 1` workers.
    pub fn new(cores: Vec<EnvCore>, threads: usize) -> std::io::Result<Pool> {
        let shared = Arc::new(Shared {
            cores: cores.into_iter().map(Mutex::new).collect(),
            job: Mutex::new(None),
            generation: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let mut pool = Pool {
            shared,
            workers: Vec::new(),
        };
        for w in 1..threads.max(1) {
            let shared = Arc::clone(&pool.shared);
            // On an error, dropping `pool` stops the workers already started.
            pool.workers.push(
                thread::Builder::new()
                    .name(format!("naohrl-vec-{w}"))
                    .spawn(move || work(&shared))?,
            );
        }
        Ok(pool)
    }

    /// `work` on every environment; the outcomes in environment order. A panic in any
    /// thread is resumed here, once every environment has finished.
    pub fn run(&self, work: Work) -> Vec<PyResult<Outcome>> {
        let n = self.shared.cores.len();
        debug_assert_eq!(work.len(), n);
        let job = Arc::new(Job {
            work,
            next: AtomicUsize::new(0),
            remaining: AtomicUsize::new(n),
            results: (0..n).map(|_| Mutex::new(None)).collect(),
            caller: thread::current(),
        });
        if !self.workers.is_empty() {
            *lock(&self.shared.job) = Some(Arc::clone(&job));
            self.shared.generation.fetch_add(1, Ordering::Release);
            for w in &self.workers {
                w.thread().unpark();
            }
        }
        job.help(&self.shared.cores);
        wait_until(|| job.remaining.load(Ordering::Acquire) == 0);
        job.results
            .iter()
            .map(|r| match lock(r).take().expect("every environment ran") {
                Ok(outcome) => outcome,
                Err(panic) => resume_unwind(panic),
            })
            .collect()
    }
}

/// A worker: helps with every job posted until told to stop.
fn work(shared: &Shared) {
    let mut seen = 0;
    loop {
        wait_until(|| shared.generation.load(Ordering::Acquire) != seen);
        seen = shared.generation.load(Ordering::Acquire);
        if shared.stop.load(Ordering::Acquire) {
            return;
        }
        let job = lock(&shared.job).clone();
        if let Some(job) = job {
            job.help(&shared.cores);
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        self.shared.generation.fetch_add(1, Ordering::Release);
        for w in self.workers.drain(..) {
            w.thread().unpark();
            let _ = w.join();
        }
    }
}
