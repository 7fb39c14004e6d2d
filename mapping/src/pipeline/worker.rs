//! A detector in its own thread: frames in through a one-slot mailbox (a newer frame
//! replaces one still waiting, so the detector always works on the freshest frame and the
//! caller never blocks), results out through a channel. A caller that hands over a frame
//! only when the worker is [`DetectorWorker::idle`] keeps the pipeline's newest frame for it
//! instead: the detector then runs as fast as it can on the freshest frame, and no frame is
//! dropped after its geometry was kept for it.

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
    /// A frame taken from the mailbox whose result is not sent yet.
    working: bool,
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
                working: false,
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
                        m.working = true;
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
                    // Sent while the mailbox is held: a caller that sees the worker idle
                    // finds this result in the channel.
                    let Ok(mut m) = mb.0.lock() else { return };
                    m.working = false;
                    if tx.send(r).is_err() {
                        return;
                    }
                    drop(m);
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

    /// `true` when no frame waits and the detector is not working on one: a frame submitted
    /// now is detected at once, and the results of every frame before it are ready for
    /// [`DetectorWorker::try_recv`].
    pub fn idle(&self) -> bool {
        self.mailbox
            .0
            .lock()
            .is_ok_and(|m| m.frame.is_none() && !m.working && !m.closed)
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

#[cfg(test)]
mod tests {
    use super::*;
    use models::RgbImage;
    use std::sync::mpsc::SyncSender;

    /// Detects nothing, once the test lets it (one `()` per frame), and says which frame it
    /// started on.
    struct Gated {
        started: SyncSender<u32>,
        go: Receiver<()>,
    }

    impl Detector for Gated {
        fn name(&self) -> &str {
            "gated"
        }
        fn detect(
            &mut self,
            image: &RgbImage,
            _labels: &[String],
            _opts: &DetectOptions,
        ) -> Result<Detections, ModelError> {
            let _ = self.started.send(image.width());
            let _ = self.go.recv();
            Ok(Detections::default())
        }
    }

    fn frame(stamp_ns: u64, width: u32) -> DetectionFrame {
        DetectionFrame {
            stamp_ns,
            topic: "/camera".into(),
            image: Arc::new(RgbImage::new(width, 1)),
        }
    }

    #[test]
    fn idle_only_when_no_frame_waits_or_runs_and_its_result_is_ready() {
        let (started_tx, started) = std::sync::mpsc::sync_channel(4);
        let (go, go_rx) = channel();
        let worker = DetectorWorker::spawn(
            Box::new(Gated {
                started: started_tx,
                go: go_rx,
            }),
            vec!["chair".into()],
            DetectOptions::default(),
        );
        assert!(worker.idle());
        assert!(!worker.submit(frame(1, 1)));
        assert!(!worker.idle());
        assert_eq!(started.recv().unwrap(), 1);
        // Working on frame 1: not idle; a frame submitted now waits, a newer one replaces it.
        assert!(!worker.idle());
        assert!(!worker.submit(frame(2, 2)));
        assert!(worker.submit(frame(3, 3)));
        assert_eq!(worker.dropped(), 1);
        go.send(()).unwrap();
        assert_eq!(
            started.recv().unwrap(),
            3,
            "the newest waiting frame runs next"
        );
        assert_eq!(
            worker
                .recv_timeout(Duration::from_secs(60))
                .unwrap()
                .stamp_ns,
            1
        );
        assert!(!worker.idle());
        go.send(()).unwrap();
        let r = worker.recv_timeout(Duration::from_secs(60)).unwrap();
        assert_eq!(r.stamp_ns, 3);
        assert!(r.result.is_ok());
        // The last result received: the worker is idle, nothing else is left to receive.
        assert!(worker.idle());
        assert!(worker.try_recv().is_none());
    }
}
