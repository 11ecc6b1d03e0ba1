//! The vector env's environments in groups of consecutive ones: the calling thread steps
//! the first group, and each other group lives on a worker thread of its own for the
//! vector env's life. A step hands a worker its share through a slot the worker spins on
//! for a while before it parks, and the caller spins the same way for the answer: waking
//! a parked thread (rayon's hand-over, a channel) costs tens of microseconds here, against
//! a step of about 120, while the gap between two steps from Python is a few.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

use naohrl::task::ACTION_DIM;
use pyo3::PyResult;

use crate::core::{EnvCore, Outcome};

/// How long a waiting thread spins before it parks: longer than Python's side of a step,
/// short enough that a caller busy elsewhere (a policy, a learner) loses little CPU.
const SPIN: Duration = Duration::from_micros(50);

/// What a group of environments does, for each of its environments.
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

    /// The first `k` environments' work, leaving the rest in `self`.
    fn split_off_front(&mut self, k: usize) -> Work {
        match self {
            Work::Reset(seeds) => {
                let rest = seeds.split_off(k);
                Work::Reset(std::mem::replace(seeds, rest))
            }
            Work::Step { actions, seeds } => {
                let rest_actions = actions.split_off(k * ACTION_DIM);
                let rest_seeds = seeds.split_off(k);
                Work::Step {
                    actions: std::mem::replace(actions, rest_actions),
                    seeds: std::mem::replace(seeds, rest_seeds),
                }
            }
        }
    }
}

fn run(cores: &mut [EnvCore], work: Work) -> Vec<PyResult<Outcome>> {
    debug_assert_eq!(cores.len(), work.len());
    match work {
        Work::Reset(seeds) => cores
            .iter_mut()
            .zip(seeds)
            .map(|(core, seed)| Ok(core.reset(seed)))
            .collect(),
        Work::Step { actions, seeds } => cores
            .iter_mut()
            .zip(actions.chunks_exact(ACTION_DIM))
            .zip(seeds)
            .map(|((core, action), seed)| match seed {
                Some(seed) => Ok(core.reset(seed)),
                None => core.step(action),
            })
            .collect(),
    }
}

/// One value handed from one thread to another, one at a time.
struct Slot<T> {
    full: AtomicBool,
    value: Mutex<Option<T>>,
}

impl<T> Slot<T> {
    fn new() -> Slot<T> {
        Slot {
            full: AtomicBool::new(false),
            value: Mutex::new(None),
        }
    }

    /// Puts `value` and wakes `taker` if it parked (unpark is one atomic swap otherwise).
    fn put(&self, value: T, taker: &Thread) {
        *self.value.lock().unwrap_or_else(PoisonError::into_inner) = Some(value);
        self.full.store(true, Ordering::Release);
        taker.unpark();
    }

    /// Waits for a value: spins for `SPIN`, then parks (an unpark before the park makes it
    /// return at once, so no wake-up is lost).
    fn take(&self) -> T {
        let start = Instant::now();
        let mut spins = 0u32;
        while !self.full.load(Ordering::Acquire) {
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                thread::park();
            }
        }
        self.full.store(false, Ordering::Relaxed);
        self.value
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take()
            .expect("a full slot holds a value")
    }
}

type Answer = thread::Result<Vec<PyResult<Outcome>>>;

struct Worker {
    /// Work and the thread to answer; None: stop.
    inbox: Arc<Slot<Option<(Work, Thread)>>>,
    outbox: Arc<Slot<Answer>>,
    len: usize,
    thread: Thread,
    handle: Option<JoinHandle<()>>,
}

pub struct Groups {
    first: Vec<EnvCore>,
    workers: Vec<Worker>,
}

impl Groups {
    /// `cores` in `threads` groups of consecutive environments (the last ones smaller).
    pub fn new(mut cores: Vec<EnvCore>, threads: usize) -> std::io::Result<Groups> {
        let group = cores.len().div_ceil(threads.max(1)).max(1);
        let mut rest = cores.split_off(group.min(cores.len()));
        let first = cores;
        let mut workers = Vec::new();
        while !rest.is_empty() {
            let tail = rest.split_off(group.min(rest.len()));
            let mut mine = std::mem::replace(&mut rest, tail);
            let inbox = Arc::new(Slot::<Option<(Work, Thread)>>::new());
            let outbox = Arc::new(Slot::new());
            let len = mine.len();
            let (i, o) = (Arc::clone(&inbox), Arc::clone(&outbox));
            let handle = thread::Builder::new()
                .name(format!("naohrl-vec-{}", workers.len()))
                .spawn(move || {
                    while let Some((work, caller)) = i.take() {
                        let answer = catch_unwind(AssertUnwindSafe(|| run(&mut mine, work)));
                        o.put(answer, &caller);
                    }
                })?;
            workers.push(Worker {
                inbox,
                outbox,
                len,
                thread: handle.thread().clone(),
                handle: Some(handle),
            });
        }
        Ok(Groups { first, workers })
    }

    pub fn len(&self) -> usize {
        self.first.len() + self.workers.iter().map(|w| w.len).sum::<usize>()
    }

    /// `work` (for every environment, in order) on every group at once; the outcomes in
    /// environment order. A panic in a worker is resumed here.
    pub fn run(&mut self, mut work: Work) -> Vec<PyResult<Outcome>> {
        let n = work.len();
        debug_assert_eq!(n, self.len());
        let mine = work.split_off_front(self.first.len());
        let me = thread::current();
        for w in &self.workers {
            let theirs = work.split_off_front(w.len);
            w.inbox.put(Some((theirs, me.clone())), &w.thread);
        }
        // Every answer is taken, even after a panic, so that none is left for the next run.
        let mut answers = vec![catch_unwind(AssertUnwindSafe(|| {
            run(&mut self.first, mine)
        }))];
        answers.extend(self.workers.iter().map(|w| w.outbox.take()));
        let mut outcomes = Vec::with_capacity(n);
        for answer in answers {
            match answer {
                Ok(o) => outcomes.extend(o),
                Err(p) => resume_unwind(p),
            }
        }
        outcomes
    }
}

impl Drop for Groups {
    fn drop(&mut self) {
        for w in &mut self.workers {
            w.inbox.put(None, &w.thread);
            if let Some(h) = w.handle.take() {
                let _ = h.join();
            }
        }
    }
}
