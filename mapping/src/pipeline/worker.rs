//! A detector in its own thread: frames in through a one-slot mailbox (a newer frame
//! replaces one still waiting, so the detector always works on the freshest frame and the
//! caller never blocks), results out through a channel.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use models::{DetectOptions, Detections, Detector, ModelError};

use super::DetectionFrame;

/// What the worker made of one frame.
#[derive(Debug)]
pub struct WorkerResult {
    /// The frame's stamp, ns.
    pub stamp_ns: u64,
    /// The frame's topic.
    pub topic: String,
    /// The detections, or the backend's error.
    pub result: Result<Detections, ModelError>,
    /// Wall time the detector took, s.
    pub detect_s: f64,
    /// Wall time from [`DetectorWorker::submit`] to the result, s.
    pub latency_s: f64,
}

struct Mailbox {
    frame: Option<(DetectionFrame, Instant)>,
    labels: Vec<String>,
    closed: bool,
    dropped: usize,
}

/// Runs a [`Detector`] on its own thread. Dropping the worker stops the thread.
pub struct DetectorWorker {
    mailbox: Arc<(Mutex<Mailbox>, Condvar)>,
    results: Receiver<WorkerResult>,
    thread: Option<JoinHandle<()>>,
}

impl DetectorWorker {
    /// Starts the thread with `detector`, the vocabulary `labels` and thresholds `opts`.
    pub fn spawn(
        mut detector: Box<dyn Detector + Send>,
        labels: Vec<String>,
        opts: DetectOptions,
    ) -> Self {
        let mailbox = Arc::new((
            Mutex::new(Mailbox {
                frame: None,
                labels,
                closed: false,
                dropped: 0,
            }),
            Condvar::new(),
        ));
        let (tx, results): (Sender<WorkerResult>, _) = channel();
        let mb = mailbox.clone();
        let thread = std::thread::Builder::new()
            .name("detector".into())
            .spawn(move || {
                loop {
                    let (frame, submitted, labels) = {
                        let (lock, cv) = &*mb;
                        let Ok(mut m) = lock.lock() else { return };
                        while m.frame.is_none() && !m.closed {
                            m = match cv.wait(m) {
                                Ok(m) => m,
                                Err(_) => return,
                            };
                        }
                        if m.closed {
                            return;
                        }
                        let (f, t) = m.frame.take().expect("checked above");
                        (f, t, m.labels.clone())
                    };
                    let started = Instant::now();
                    let result = detector.detect(&frame.image, &labels, &opts);
                    let r = WorkerResult {
                        stamp_ns: frame.stamp_ns,
                        topic: frame.topic,
                        result,
                        detect_s: started.elapsed().as_secs_f64(),
                        latency_s: submitted.elapsed().as_secs_f64(),
                    };
                    if tx.send(r).is_err() {
                        return;
                    }
                }
            })
            .ok();
        DetectorWorker {
            mailbox,
            results,
            thread,
        }
    }

    /// Hands a frame to the detector; a frame still waiting is dropped (returns `true` then).
    pub fn submit(&self, frame: DetectionFrame) -> bool {
        let (lock, cv) = &*self.mailbox;
        let Ok(mut m) = lock.lock() else {
            return false;
        };
        let replaced = m.frame.replace((frame, Instant::now())).is_some();
        if replaced {
            m.dropped += 1;
        }
        cv.notify_one();
        replaced
    }

    /// The vocabulary for the frames from now on.
    pub fn set_labels(&self, labels: Vec<String>) {
        if let Ok(mut m) = self.mailbox.0.lock() {
            m.labels = labels;
        }
    }

    /// Frames replaced before the detector got to them.
    pub fn dropped(&self) -> usize {
        self.mailbox.0.lock().map_or(0, |m| m.dropped)
    }

    /// A finished result, if one is ready (never blocks).
    pub fn try_recv(&self) -> Option<WorkerResult> {
        self.results.try_recv().ok()
    }

    /// Waits up to `timeout` for a result; `None` on timeout or when the thread has ended.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<WorkerResult> {
        self.results.recv_timeout(timeout).ok()
    }

    /// `true` while a frame waits for the detector.
    pub fn busy(&self) -> bool {
        self.mailbox.0.lock().is_ok_and(|m| m.frame.is_some())
    }
}

impl Drop for DetectorWorker {
    fn drop(&mut self) {
        if let Ok(mut m) = self.mailbox.0.lock() {
            m.closed = true;
        }
        self.mailbox.1.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
