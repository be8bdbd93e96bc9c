//! Where a drawing goes: an `.rrd` file (headless), a viewer this process
//! starts, or a viewer already running.

use std::path::PathBuf;
use std::time::Duration;

use meshwatch_ingest::AtomicFile;

use rerun::sink::{FileSink, FileSinkOptions};
use rerun::{RecordingStream, RecordingStreamBuilder, RecordingStreamError, SpawnError};

use crate::VizError;

/// The application id of every meshwatch recording (the viewer keeps one
/// blueprint per application).
pub(crate) const APPLICATION_ID: &str = "meshwatch";

/// How long a spawned viewer gets to start listening.
const VIEWER_START: Duration = Duration::from_secs(20);

/// How long a viewer gets to take the data before the drawing gives up.
const VIEWER_FLUSH: Duration = Duration::from_secs(60);

/// Where to draw.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Sink {
    /// Write an `.rrd` file: no display, no viewer process.
    Rrd(PathBuf),
    /// Start a Rerun viewer (`rerun` on PATH) and stream to it; a viewer
    /// already listening on the default port is used instead.
    Spawn,
    /// Stream to a running viewer: a `rerun+http://HOST:PORT/proxy` URL (or
    /// `HOST:PORT`); `None` or empty: the viewer's default,
    /// `rerun+http://127.0.0.1:9876/proxy`.
    Connect(Option<String>),
}

impl Sink {
    /// Where the drawing goes, for a message.
    pub fn describe(&self) -> String {
        match self {
            Sink::Rrd(p) => p.display().to_string(),
            Sink::Spawn => "a new Rerun viewer".to_string(),
            Sink::Connect(url) => connect_url(url.as_deref()),
        }
    }

    pub(crate) fn open(&self, head: &Head<'_>) -> Result<Open, VizError> {
        let id = recording_id(head);
        let builder = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_id(id.as_str())
            .send_properties(true)
            .recording_name(head.name)
            .recording_started(rerun::datatypes::TimeInt(
                i64::try_from(head.start_ns).unwrap_or(i64::MAX),
            ))
            // What was asked for is drawn, whatever the RERUN variable says.
            .enabled(true);
        match self {
            Sink::Rrd(dest) => {
                let file = AtomicFile::new(dest);
                let saved = if head.footer {
                    builder.save(file.path())
                } else {
                    let options = FileSinkOptions {
                        write_footer: false,
                    };
                    FileSink::with_options(file.path(), options)
                        .map_err(RecordingStreamError::from)
                        .and_then(|sink| builder.set_sinks((sink,)))
                };
                let rec = saved.map_err(|e| match e {
                    RecordingStreamError::FileSink(source) => VizError::Io {
                        what: format!("creating {}", file.path().display()),
                        source: std::io::Error::other(source.to_string()),
                    },
                    e => e.into(),
                })?;
                Ok(Open {
                    id,
                    rec: Some(rec),
                    file: Some(file),
                    what: self.describe(),
                })
            }
            Sink::Spawn => {
                // What `RecordingStreamBuilder::spawn` does, with a check between
                // the two steps: a viewer that died at start (no display) is an
                // error now, not a flush timeout later.
                // Not the SDK's wait_for_bind: a debug build asserts when
                // the viewer fails to bind, where this should say why.
                let opts = rerun::SpawnOptions::default();
                let port = rerun::spawn(&opts)
                    .map_err(|e| match e {
                        SpawnError::ExecutableNotFoundInPath { .. } => VizError::ViewerNotFound,
                        e => VizError::Rerun(e.into()),
                    })?
                    .port;
                let url = format!("rerun+http://127.0.0.1:{port}/proxy");
                let started = std::time::Instant::now();
                while !listening(&url) && started.elapsed() < VIEWER_START {
                    std::thread::sleep(Duration::from_millis(250));
                }
                if !listening(&url) {
                    return Err(VizError::ViewerDidNotStart { url });
                }
                let rec = builder.connect_grpc_opts(url)?;
                Ok(Open {
                    id,
                    rec: Some(rec),
                    file: None,
                    what: self.describe(),
                })
            }
            Sink::Connect(url) => {
                let url = connect_url(url.as_deref());
                // Fail now, not after the flush timeout, when nobody listens.
                if !listening(&url) {
                    return Err(VizError::NoViewerAt { url });
                }
                let rec = builder.connect_grpc_opts(url)?;
                Ok(Open {
                    id,
                    rec: Some(rec),
                    file: None,
                    what: self.describe(),
                })
            }
        }
    }
}

/// `rerun+http://HOST:PORT/proxy` from what the user gave.
fn connect_url(url: Option<&str>) -> String {
    match url.map(str::trim).filter(|u| !u.is_empty()) {
        None => rerun::DEFAULT_CONNECT_URL.to_string(),
        Some(u) if u.contains("://") => u.to_string(),
        Some(host_port) => format!("rerun+http://{host_port}/proxy"),
    }
}

/// Whether something accepts TCP connections at the URL's host and port.
fn listening(url: &str) -> bool {
    use std::net::{TcpStream, ToSocketAddrs};
    let authority = url
        .split_once("://")
        .map_or(url, |(_, rest)| rest)
        .split('/')
        .next()
        .unwrap_or_default();
    let Ok(addrs) = authority.to_socket_addrs() else {
        return false;
    };
    addrs
        .into_iter()
        .any(|a| TcpStream::connect_timeout(&a, Duration::from_secs(2)).is_ok())
}

/// What a recording is known by when it opens, before the log is replayed.
pub(crate) struct Head<'a> {
    pub name: &'a str,
    /// Log time of the log's first message, ns since the epoch.
    pub start_ns: u64,
    pub robots: &'a [String],
    /// Whether an `.rrd` ends with its footer ([`crate::DrawOptions::without_footer`]).
    pub footer: bool,
}

/// A recording id that is a function of the log: the same log gives the
/// same id, different logs different ones (FNV-1a over its name, its start
/// and its robots).
fn recording_id(head: &Head<'_>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    eat(head.name.as_bytes());
    eat(&head.start_ns.to_le_bytes());
    for n in head.robots {
        eat(n.as_bytes());
        eat(&[0]);
    }
    format!("meshwatch-{h:016x}")
}

/// An open recording; [`Open::finish`] completes it.
pub(crate) struct Open {
    /// The recording id (see [`recording_id`]).
    pub id: String,
    pub rec: Option<RecordingStream>,
    /// For a file: where it goes once complete.
    file: Option<AtomicFile>,
    what: String,
}

impl Open {
    pub(crate) fn rec(&self) -> &RecordingStream {
        self.rec
            .as_ref()
            .expect("the stream is only taken by finish and drop")
    }

    /// Flushes; for a file, closes it and moves it into place. Returns the
    /// file's size.
    pub(crate) fn finish(mut self) -> Result<Option<u64>, VizError> {
        let rec = self
            .rec
            .take()
            .expect("the stream is only taken by finish and drop");
        let flushed = if self.file.is_some() {
            rec.flush_blocking()
        } else {
            rec.flush_with_timeout(VIEWER_FLUSH)
        };
        // Dropping the last handle closes the sink (a file sink writes its
        // footer and joins its thread).
        drop(rec);
        flushed.map_err(|e| VizError::Flush {
            sink: self.what.clone(),
            message: if self.file.is_some() {
                e.to_string()
            } else {
                format!("{e} (is a Rerun viewer running there? start one with `rerun`)")
            },
        })?;
        let Some(file) = self.file.take() else {
            return Ok(None);
        };
        Ok(Some(file.commit()?))
    }
}

impl Drop for Open {
    /// An unfinished file is removed, never left half-written: the stream
    /// closes its file first, then the uncommitted [`AtomicFile`] goes.
    fn drop(&mut self) {
        drop(self.rec.take());
        drop(self.file.take());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connect_accepts_a_url_a_host_and_port_or_nothing() {
        assert_eq!(connect_url(None), "rerun+http://127.0.0.1:9876/proxy");
        assert_eq!(connect_url(Some("")), "rerun+http://127.0.0.1:9876/proxy");
        assert_eq!(
            connect_url(Some("10.0.0.2:9000")),
            "rerun+http://10.0.0.2:9000/proxy"
        );
        assert_eq!(
            connect_url(Some("rerun+http://h:1/proxy")),
            "rerun+http://h:1/proxy"
        );
    }
}
