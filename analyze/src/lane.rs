//! A thread that runs the jobs it is handed, one at a time, in the order
//! they were given ([`Lane`]): the forensic bank's batches, and the
//! reader's when the caller puts both on one lane. On two cores that is
//! two busy threads, the replay's and a lane's, where a thread for each
//! would have three take turns on two cores.

use std::any::Any;
use std::fmt;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

type Job = Box<dyn FnOnce() + Send + 'static>;
type Panic = Box<dyn Any + Send + 'static>;

/// A handle on a job thread; clones share the thread. The thread ends,
/// and is joined, when the last handle is dropped, after every job given.
///
/// A job that panics does not end the thread: the panic is kept for
/// [`Lane::resume_panic`], and the jobs after it still run, so that no one
/// waiting on them waits for ever (a job whose state the panic poisoned
/// should hand back what it was given and stop).
#[derive(Clone)]
pub struct Lane {
    inner: Arc<Inner>,
}

struct Inner {
    jobs: Option<Sender<Job>>,
    /// Jobs given and not yet started.
    queued: Arc<AtomicUsize>,
    thread: Option<JoinHandle<()>>,
    panic: Arc<Mutex<Option<Panic>>>,
}

impl Lane {
    /// A lane on a new thread named `name`; `None` when the system gives
    /// no thread.
    pub fn spawn(name: &str) -> Option<Lane> {
        let (jobs, inbox) = channel::<Job>();
        let panic = Arc::new(Mutex::new(None));
        let kept = Arc::clone(&panic);
        let queued = Arc::new(AtomicUsize::new(0));
        let done = Arc::clone(&queued);
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                for job in inbox {
                    done.fetch_sub(1, Ordering::AcqRel);
                    if let Err(p) = catch_unwind(AssertUnwindSafe(job)) {
                        let mut slot = kept.lock().unwrap_or_else(|e| e.into_inner());
                        slot.get_or_insert(p);
                    }
                }
            })
            .ok()?;
        Some(Lane {
            inner: Arc::new(Inner {
                jobs: Some(jobs),
                queued,
                thread: Some(thread),
                panic,
            }),
        })
    }

    /// Runs `job` on the lane after every job given before it. A job must
    /// not hold a handle on its own lane: the last handle joins the thread.
    pub fn run(&self, job: impl FnOnce() + Send + 'static) {
        self.inner.queued.fetch_add(1, Ordering::AcqRel);
        let sent = self.inner.jobs.as_ref().map(|tx| tx.send(Box::new(job)));
        // The thread only ends when the last handle goes, so it is there.
        debug_assert!(matches!(sent, Some(Ok(()))), "the lane's thread is gone");
    }

    /// Jobs given and not yet started: how far behind the lane is.
    pub fn queued(&self) -> usize {
        self.inner.queued.load(Ordering::Acquire)
    }

    /// Waits until every job given so far has run.
    pub fn wait(&self) {
        let (done, finished) = channel::<()>();
        self.run(move || {
            let _ = done.send(());
        });
        let _ = finished.recv();
    }

    /// Re-raises, here, the first panic of a job on the lane, if one did.
    pub fn resume_panic(&self) {
        let p = self
            .inner
            .panic
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        if let Some(p) = p {
            resume_unwind(p);
        }
    }
}

/// A value a job holds and gives back over `to` when it is done with it,
/// also when the job panics: whoever waits for it does not wait for ever.
pub struct GiveBack<T> {
    value: Option<T>,
    to: Sender<T>,
}

impl<T> GiveBack<T> {
    /// `value`, to go back over `to`.
    pub fn new(value: T, to: Sender<T>) -> Self {
        GiveBack {
            value: Some(value),
            to,
        }
    }

    /// The value, until it goes back.
    pub fn get_mut(&mut self) -> &mut T {
        self.value.as_mut().expect("held until dropped")
    }
}

impl<T> Drop for GiveBack<T> {
    fn drop(&mut self) {
        if let Some(v) = self.value.take() {
            // The receiver may be gone: then nobody waits for it.
            let _ = self.to.send(v);
        }
    }
}

impl Drop for Inner {
    fn drop(&mut self) {
        drop(self.jobs.take());
        if let Some(thread) = self.thread.take() {
            if thread.thread().id() != std::thread::current().id() {
                let _ = thread.join();
            }
        }
    }
}

impl fmt::Debug for Lane {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = self.inner.thread.as_ref().and_then(|t| t.thread().name());
        f.debug_struct("Lane").field("thread", &name).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_run_in_the_order_given_and_a_panic_is_kept_for_later() {
        let lane = Lane::spawn("test-lane").expect("a thread");
        let seen = Arc::new(Mutex::new(Vec::new()));
        for k in 0..100 {
            let seen = Arc::clone(&seen);
            lane.run(move || {
                assert_ne!(k, 50, "job 50 fails");
                seen.lock().unwrap().push(k);
            });
        }
        lane.wait();
        assert_eq!(lane.queued(), 0, "every job has started");
        let seen = seen.lock().unwrap().clone();
        let expected: Vec<i32> = (0..100).filter(|&k| k != 50).collect();
        assert_eq!(seen, expected, "the jobs after the panic ran, in order");
        let raised = catch_unwind(AssertUnwindSafe(|| lane.resume_panic()));
        let message = raised.expect_err("the panic is raised again");
        let text = message
            .downcast_ref::<String>()
            .cloned()
            .unwrap_or_default();
        assert!(text.contains("job 50 fails"), "{text}");
        // Taken once.
        lane.resume_panic();
    }

    #[test]
    fn a_value_given_to_a_job_comes_back_even_when_the_job_panics() {
        let lane = Lane::spawn("test-give-back").expect("a thread");
        let (to, back) = channel::<Vec<u8>>();
        for k in 0..3u8 {
            let mut held = GiveBack::new(vec![k], to.clone());
            lane.run(move || {
                held.get_mut().push(10);
                assert_ne!(k, 1, "job 1 fails");
            });
        }
        drop(to);
        let mut returned: Vec<Vec<u8>> = back.iter().collect();
        returned.sort();
        assert_eq!(returned, [vec![0, 10], vec![1, 10], vec![2, 10]]);
        let raised = catch_unwind(AssertUnwindSafe(|| lane.resume_panic()));
        assert!(raised.is_err(), "job 1's panic is kept");
    }
}
