//! `TrainSession`: one run of `odegrud train` driven from Python.
//!
//! The library's trainer runs on a thread with a large stack, without the GIL; it reports
//! each batch and epoch to a [`TrainObserver`] that forwards them over a channel. The
//! calling (main) thread waits on that channel in short slices, and between them takes the
//! GIL to hand the events to Python's progress callback and to run Python's signal
//! handlers: Ctrl-C asks the trainer to stop after the batch under way, and the run then
//! resumes from its last finished epoch (`resume=True`, or `odegrud train --resume`).
//!
//! With a progress callback the trainer waits after each report until Python has seen it,
//! so a callback that raises stops the run after exactly the batch it was shown, and sees
//! nothing after it raised (without the wait the trainer ran on, and where it stopped
//! depended on thread timing).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Mutex;
use std::time::Duration;

use odegrud::data::DataArgs;
use odegrud::data::PreparedData;
use odegrud::train::checkpoint::RunDir;
use odegrud::train::config::ExperimentConfig;
use odegrud::train::epoch_record::EpochRecord;
use odegrud::train::observer::{Interrupted, TrainObserver};
use odegrud::train::run_start::{check_can_start, TrainOptions};
use odegrud::train::session::load_data;
use odegrud::util::stack::BIG_STACK_BYTES;
use pyo3::prelude::*;

use crate::{detached, one_cache_writer};
use crate::errors::{to_py, Step, TrainingStopped};

/// What the trainer reports, in the order it happens.
enum Event {
    Batch { done: usize, total: usize, epoch: usize, loss: f64 },
    Epoch { record: String },
}

/// Forwards the trainer's reports to the waiting thread; `stop` is set by that thread.
struct ChannelObserver {
    events: Sender<Event>,
    /// One message per report once the waiting thread has handled it (set when there is a
    /// progress callback to wait for; behind a mutex because a receiver is not Sync).
    handled: Option<Mutex<Receiver<()>>>,
    stop: AtomicBool,
}

impl ChannelObserver {
    fn report(&self, event: Event) {
        // A closed channel means the caller is gone: nothing to report to, nothing to wait for.
        if self.events.send(event).is_err() {
            return;
        }
        if let Some(handled) = &self.handled {
            let _ = handled.lock().expect("one trainer thread").recv();
        }
    }
}

impl TrainObserver for ChannelObserver {
    fn batch(&self, done: usize, total: usize, epoch: usize, loss: f64) {
        self.report(Event::Batch { done, total, epoch, loss });
    }
    fn epoch(&self, record: &EpochRecord, _line: &str) {
        let record = serde_json::to_string(record).unwrap_or_default();
        self.report(Event::Epoch { record });
    }
    fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

#[pyclass(module = "odegrud._odegrud")]
pub struct TrainSession {
    cfg: ExperimentConfig,
    data: PreparedData,
    run: RunDir,
    resume: bool,
}

#[pymethods]
impl TrainSession {
    /// Reads the config with its `overrides` (`section.key=value`, as `--set`), checks that
    /// the run folder can start (or, with `resume`, resume), and prepares the data (or loads
    /// its cache), as `odegrud train` does before its first epoch.
    #[new]
    #[pyo3(signature = (config, overrides, resume = false))]
    fn new(py: Python<'_>, config: PathBuf, overrides: Vec<String>, resume: bool) -> PyResult<Self> {
        let cfg = ExperimentConfig::load(&config, &overrides).map_err(|e| to_py(Step::Config, e))?;
        let run = RunDir::new(cfg.output.dir.join(cfg.run_name()));
        // Before the data is prepared, as `odegrud train`: a refused run builds no cache.
        check_can_start(&run, resume).map_err(|e| to_py(Step::Training, e))?;
        let for_data = cfg.clone();
        let data = detached(py, move || one_cache_writer(|| load_data(&for_data, &DataArgs::default()))).map_err(|e| to_py(Step::Data, e))?;
        Ok(Self { cfg, data, run, resume })
    }

    /// The run folder.
    #[getter]
    fn run_dir(&self) -> PathBuf {
        self.run.root.clone()
    }

    /// The config's epoch budget (`training.epochs`).
    #[getter]
    fn epochs(&self) -> usize {
        self.cfg.training.epochs
    }

    /// The resolved config (YAML), as saved in the run folder.
    fn config_yaml(&self) -> PyResult<String> {
        self.cfg.to_yaml().map_err(|e| to_py(Step::Config, e))
    }

    /// Trains the run to its end and returns its summary (the JSON `odegrud train` prints).
    /// `progress(kind, *values)` is called with ("batch", done, total, epoch, loss) after each
    /// training batch and ("epoch", record_json) after each epoch. Ctrl-C, or an exception
    /// from `progress`, stops the run after the batch under way: raises `TrainingStopped`
    /// (args: message, epochs finished) after a Ctrl-C, the callback's exception otherwise.
    #[pyo3(signature = (progress = None))]
    fn train(&mut self, py: Python<'_>, progress: Option<Py<PyAny>>) -> PyResult<Option<String>> {
        let (tx, rx) = channel();
        // Behind a mutex so the GIL-free wait below may borrow it (a receiver is not Sync).
        let rx = Mutex::new(rx);
        let (handled_tx, handled_rx) = channel();
        let handled = progress.as_ref().map(|_| Mutex::new(handled_rx));
        let observer = ChannelObserver { events: tx, handled, stop: AtomicBool::new(false) };
        let opts = TrainOptions { resume: self.resume, stop_after: None, observer: Some(&observer) };
        let (cfg, data, run) = (&self.cfg, &self.data, &self.run);
        let mut python_error: Option<PyErr> = None;
        let result = std::thread::scope(|scope| {
            let worker = std::thread::Builder::new()
                .stack_size(BIG_STACK_BYTES)
                .spawn_scoped(scope, move || odegrud::train::run::train(cfg, data, run, opts))
                .expect("could not spawn the training thread");
            while !worker.is_finished() {
                let events = py.detach(|| next_events(&rx.lock().expect("one waiter")));
                let received = events.len();
                // After the first error Python is shown nothing more: the run is stopping.
                let outcome = match python_error {
                    Some(_) => Ok(()),
                    None => py.check_signals().and_then(|()| deliver(py, progress.as_ref(), events)),
                };
                if let Err(e) = outcome {
                    observer.stop.store(true, Ordering::SeqCst);
                    python_error = Some(e);
                }
                // Released only now, so a stop asked for above is seen before the next batch.
                for _ in 0..received {
                    let _ = handled_tx.send(());
                }
            }
            let last = rx.lock().expect("one waiter").try_iter().collect();
            if python_error.is_none() {
                if let Err(e) = deliver(py, progress.as_ref(), last) {
                    python_error = Some(e);
                }
            }
            worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        });
        self.resume = self.run.has_checkpoint();
        match result {
            Err(e) if e.downcast_ref::<Interrupted>().is_some() => {
                let stopped = e.downcast_ref::<Interrupted>().expect("checked").clone();
                Err(match python_error {
                    Some(err) if !err.is_instance_of::<pyo3::exceptions::PyKeyboardInterrupt>(py) => err,
                    _ => TrainingStopped::new_err((format!("{e:#}"), stopped.epochs_done)),
                })
            }
            Err(e) => Err(to_py(Step::Training, e)),
            Ok(summary) => {
                if let Some(err) = python_error {
                    return Err(err);
                }
                summary.map(|s| serde_json::to_string_pretty(&s).map_err(|e| to_py(Step::Training, e.into()))).transpose()
            }
        }
    }
}

/// The events that arrive within the next 100 ms (at least one, unless none came).
fn next_events(rx: &Receiver<Event>) -> Vec<Event> {
    let mut events = Vec::new();
    match rx.recv_timeout(Duration::from_millis(100)) {
        Ok(first) => events.push(first),
        Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return events,
    }
    events.extend(rx.try_iter());
    events
}

fn deliver(py: Python<'_>, progress: Option<&Py<PyAny>>, events: Vec<Event>) -> PyResult<()> {
    let Some(callback) = progress else { return Ok(()) };
    for event in events {
        match event {
            Event::Batch { done, total, epoch, loss } => callback.call1(py, ("batch", done, total, epoch, loss))?,
            Event::Epoch { record } => callback.call1(py, ("epoch", record))?,
        };
    }
    Ok(())
}
