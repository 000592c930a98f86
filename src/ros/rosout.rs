//! The node's own log lines on `/rosout` (rcl_interfaces/Log), as an rclcpp
//! node sends its `RCLCPP_INFO` lines: `ros2 topic echo /rosout`, rqt_console
//! and Foxglove's log panel show them.
//!
//! [`layer`] is a tracing layer (installed for every command; it does
//! nothing until a node runs) that takes INFO and above of shatter's own
//! targets. While a node runs ([`Forwarder::start`]), the layer hands each
//! line, without blocking, to a thread that publishes it: a slow `/rosout`
//! reader can make `publish` wait, and the simulation must not. Lines that
//! find the queue full are counted and dropped.

use std::sync::{
    atomic::{AtomicU64, Ordering},
    mpsc::{self, SyncSender},
    Arc, Mutex,
};

use ros2_client::{log::Log, rosout::RosoutRaw};
use tracing::{field::Field, Event, Level, Subscriber};
use tracing_subscriber::{filter::Targets, layer::Context, Layer};

/// Where the layer sends lines while a node runs.
static SINK: Mutex<Option<SyncSender<Log>>> = Mutex::new(None);

/// Lines dropped because the `/rosout` queue was full.
pub static DROPPED: AtomicU64 = AtomicU64::new(0);

/// Lines waiting for the `/rosout` thread, at most.
const QUEUE: usize = 256;

/// The tracing layer that forwards shatter's INFO, WARN and ERROR lines to
/// the running node's `/rosout`.
pub fn layer<S>() -> impl Layer<S>
where
    S: Subscriber + for<'span> tracing_subscriber::registry::LookupSpan<'span>,
{
    RosoutLayer.with_filter(Targets::new().with_target("shatter", Level::INFO))
}

struct RosoutLayer;

/// The text of an event: its message, then its other fields as `k=v`.
#[derive(Default)]
struct Text(String, String);

impl tracing::field::Visit for Text {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        } else {
            self.1.push_str(&format!(" {}={value:?}", field.name()));
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        } else {
            self.1.push_str(&format!(" {}={value}", field.name()));
        }
    }
}

impl<S: Subscriber> Layer<S> for RosoutLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let Ok(sink) = SINK.lock() else { return };
        let Some(tx) = sink.as_ref() else { return };
        let m = event.metadata();
        let level = match *m.level() {
            Level::ERROR => Log::ERROR,
            Level::WARN => Log::WARN,
            Level::INFO => Log::INFO,
            _ => Log::DEBUG,
        };
        let mut text = Text::default();
        event.record(&mut text);
        let log = Log {
            stamp: ros2_client::builtin_interfaces::Time::now(),
            level,
            name: String::new(), // the node's name, set by the publishing thread
            msg: text.0 + &text.1,
            file: m.file().unwrap_or_default().to_string(),
            function: m.module_path().unwrap_or_default().to_string(),
            line: m.line().unwrap_or(0),
        };
        if tx.try_send(log).is_err() {
            DROPPED.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The `/rosout` publishing thread of a running node.
pub struct Forwarder {
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Forwarder {
    /// Starts forwarding the layer's lines to `node`'s `/rosout` writer,
    /// under the logger name `name` (rclcpp's: the node's name, namespace
    /// dots-separated).
    pub fn start(node: &ros2_client::Node, name: String) -> Forwarder {
        let writer = node.rosout_writer();
        let (tx, rx) = mpsc::sync_channel::<Log>(QUEUE);
        let thread = std::thread::Builder::new()
            .name("shatter-rosout".into())
            .spawn(move || {
                let writer: Arc<Option<ros2_client::Publisher<Log>>> = writer;
                for mut log in rx {
                    if let Some(w) = writer.as_ref() {
                        log.name.clone_from(&name);
                        // Failures here must not log (that would loop).
                        let _ = w.publish(log);
                    }
                }
            })
            .ok();
        if let Ok(mut s) = SINK.lock() {
            *s = Some(tx);
        }
        Forwarder { thread }
    }
}

impl Drop for Forwarder {
    /// Stops forwarding; the lines queued so far are published first.
    fn drop(&mut self) {
        if let Ok(mut s) = SINK.lock() {
            *s = None;
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
