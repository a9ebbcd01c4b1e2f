//! The view's render thread: frames are rendered off the UI thread by one
//! executor whose memory keeps the artifacts a new request can reuse (the
//! node keys decide, as in `avis render`: a camera move re-runs the
//! interpolation and the shading, a time step what moved). A newer request
//! cancels the running one (between nodes, and inside the interpolation's
//! and the shading's loops); a cancelled frame is never shown.

use avis_pipeline::artifact::Image;
use avis_pipeline::executor::ExecError;
use avis_pipeline::scene::Scene;
use avis_pipeline::{BackendChoice, CacheStatus, Digest, Executor};
use avis_stages::render::{RenderError, frame_options, render_frame};
use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

/// What to render: a scene already set to the view's camera, size and aa.
#[derive(Clone, Debug)]
pub struct Request {
    /// Increasing per request; the answer carries it.
    pub id: u64,
    /// The scene, with the view's camera, render size and aa.
    pub scene: Arc<Scene>,
    /// The frame.
    pub frame: u32,
    /// The preset.
    pub quality: String,
    /// The refined image at rest (else the quick one while moving).
    pub refined: bool,
}

/// One node of a finished frame, for the timings panel.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeTiming {
    /// The node.
    pub name: String,
    /// Its wall time in seconds.
    pub seconds: f64,
    /// Computed, or reused from memory.
    pub cache: CacheStatus,
}

/// A finished frame.
#[derive(Clone)]
pub struct Frame {
    /// The request it answers.
    pub request: Request,
    /// The image (HDR, linear).
    pub image: Arc<Image>,
    /// Per node, in run order.
    pub nodes: Vec<NodeTiming>,
    /// From taking the request to the image, seconds.
    pub seconds: f64,
    /// The plan and every node's output (shared with the executor's
    /// memory, not copied), for a dump of this frame.
    pub rendered: Arc<avis_stages::render::Rendered>,
}

impl Frame {
    /// Writes this frame's dump (`avis render --dump`'s layout) to `dir`.
    pub fn dump(&self, dir: &std::path::Path) -> Result<(), avis_pipeline::dump::DumpError> {
        let r = &self.rendered;
        avis_pipeline::dump::write_dump(dir, &r.plan.dag, &r.run, &self.request.scene.file).map(drop)
    }
}

/// What the thread sends back: a frame, or why a request failed (a
/// cancelled one sends nothing).
pub type Answer = Result<Frame, String>;

enum Message {
    Render(Box<Request>),
    Quit,
}

/// The thread and its channels. Dropping it cancels what runs and joins
/// the thread.
pub struct Worker {
    to: Sender<Message>,
    from: Receiver<Answer>,
    cancel: Arc<AtomicBool>,
    busy: Arc<Mutex<Option<u64>>>,
    thread: Option<JoinHandle<()>>,
    alive: std::sync::Weak<()>,
}

impl Worker {
    /// A render thread on `backend`.
    pub fn spawn(backend: BackendChoice) -> Worker {
        let (to, inbox) = channel::<Message>();
        let (outbox, from) = channel::<Answer>();
        let cancel = Arc::new(AtomicBool::new(false));
        let busy = Arc::new(Mutex::new(None));
        let (flag, busy_w) = (cancel.clone(), busy.clone());
        // Held by the thread until its loop returns.
        let token = Arc::new(());
        let alive = Arc::downgrade(&token);
        let thread = std::thread::Builder::new()
            .name("avis-view-render".into())
            .spawn(move || {
                let _token = token;
                serve(backend, &inbox, &outbox, &flag, &busy_w)
            })
            .expect("a thread can be spawned");
        Worker { to, from, cancel, busy, thread: Some(thread), alive }
    }

    /// Alive while the render thread is: it upgrades until the thread's
    /// loop has returned (a test that the window's close ends it).
    pub fn alive(&self) -> std::sync::Weak<()> {
        self.alive.clone()
    }

    /// Asks for `request`, cancelling whatever runs now.
    pub fn request(&self, request: Request) {
        self.cancel.store(true, Ordering::Relaxed);
        let _ = self.to.send(Message::Render(Box::new(request)));
    }

    /// The newest answer since the last call, if any (older ones dropped).
    pub fn poll(&self) -> Option<Answer> {
        let mut last = None;
        while let Ok(a) = self.from.try_recv() {
            last = Some(a);
        }
        last
    }

    /// The request being rendered now, if any.
    pub fn busy(&self) -> Option<u64> {
        *self.busy.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
        let _ = self.to.send(Message::Quit);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The thread's loop: take the newest request, render it, answer.
fn serve(
    backend: BackendChoice,
    inbox: &Receiver<Message>,
    outbox: &Sender<Answer>,
    cancel: &Arc<AtomicBool>,
    busy: &Mutex<Option<u64>>,
) {
    let mut exec = Executor::new(backend).cancelled_by(cancel.clone());
    // The keys of the last quick and the last refined frame: what memory keeps.
    let mut kept: [HashSet<Digest>; 2] = Default::default();
    loop {
        let Ok(first) = inbox.recv() else { return };
        // Reset the flag before looking for newer requests: one sent after
        // this point cancels the frame below.
        cancel.store(false, Ordering::Relaxed);
        let mut next = first;
        loop {
            match inbox.try_recv() {
                Ok(m) => next = m,
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        let request = match next {
            Message::Quit => return,
            Message::Render(r) => *r,
        };
        *busy.lock().unwrap_or_else(|p| p.into_inner()) = Some(request.id);
        let start = Instant::now();
        let opts = frame_options(request.frame, Some(&request.quality));
        let result = render_frame(&request.scene, &opts, &mut exec, &mut |_| {});
        *busy.lock().unwrap_or_else(|p| p.into_inner()) = None;
        let answer = match result {
            Ok(r) => {
                kept[request.refined as usize] = r.run.reports.iter().map(|n| n.key).collect();
                exec.retain_memory(&kept[0].union(&kept[1]).copied().collect());
                let nodes = r
                    .run
                    .reports
                    .iter()
                    .filter(|n| n.cache != CacheStatus::Source)
                    .map(|n| NodeTiming { name: n.name.clone(), seconds: n.wall_s, cache: n.cache })
                    .collect();
                let image = Arc::new(r.image.clone());
                Ok(Frame { image, nodes, seconds: start.elapsed().as_secs_f64(), request, rendered: Arc::new(r) })
            }
            Err(RenderError::Exec(ExecError::Cancelled { .. })) => continue,
            Err(e) => Err(e.to_string()),
        };
        if outbox.send(answer).is_err() {
            return;
        }
    }
}
