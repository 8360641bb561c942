//! The study server: the participant's pages, the images and a small JSON API over
//! HTTP/1.1, answers stored in the study's SQLite database.
//!
//! Safety: it binds loopback unless told otherwise; it serves only its built-in pages and
//! the images the manifest lists, addressed per participant and stage (so no path from a
//! request ever reaches the file system, and image URLs do not reveal their quality
//! level); request bodies are limited to [`MAX_BODY_BYTES`], parsed strictly and
//! range-checked. The transport is hyper on tokio, made for hostile networks: headers
//! are capped at [`MAX_HEADER_BYTES`] and [`MAX_HEADERS`] and must arrive within
//! [`HEADER_TIMEOUT_S`], a body within [`BODY_TIMEOUT_S`]; a connection that moves no
//! byte for [`IDLE_TIMEOUT_S`] or lives past [`MAX_CONNECTION_S`] is closed; at most
//! [`MAX_CONNECTIONS`] are open at once, [`MAX_CONNECTIONS_PER_ADDRESS`] from one
//! address; a declared body length is never allocated, and an unread body closes the
//! connection instead of being drained.
//!
//! API (all JSON):
//! * `GET /api/study`: the texts and timings of the study.
//! * `POST /api/participants` `{"consent": true, "screen": {...}}` → `{"id": ...}`.
//! * `GET /api/participants/ID`: where the participant is, with the URLs they need.
//! * `GET /api/participants/ID/images/SLOT`: an image the current stage shows.
//! * `POST /api/participants/ID/exposures/P`: image P is going up.
//! * `POST /api/participants/ID/trials/P` `{"count", "display_ms", "frames", "decode_ms"}`.
//! * `POST /api/participants/ID/questionnaire` `{...}`.
//! * `POST /api/participants/ID/forced/P` `{"side": "left" | "right"}`.

use std::collections::HashMap;
use std::convert::Infallible;
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use http_body_util::{BodyExt, Full, Limited};
use hyper::body::{Bytes, Incoming};
use hyper::header::{CONTENT_LENGTH, CONTENT_TYPE, HeaderMap, HeaderValue, USER_AGENT};
use hyper::{Method, Request, Response, StatusCode};
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

use crate::Error;
use crate::config::Task;
use crate::db::{ForcedChoice, Questionnaire, Record, Refusal, Responses, Screen, Stage, Trial};
use crate::design;
use crate::manifest::{DATABASE_FILE, IMAGES_DIR, Manifest};

/// Largest request body accepted, in bytes.
pub const MAX_BODY_BYTES: usize = 16 * 1024;
/// Longest free-text answer, in characters.
pub const MAX_REMARKS_CHARS: usize = 2000;
/// Longest user-agent string stored, in characters.
pub const MAX_USER_AGENT_CHARS: usize = 512;
/// Threads answering requests (the runtime's workers; database work runs beside them on
/// at most [`BLOCKING_THREADS`]).
pub const WORKERS: usize = 4;
/// Threads for the database and file work of requests.
pub const BLOCKING_THREADS: usize = 8;
/// Largest request head (request line and headers), bytes; past it, 431. The pages send
/// well under 2 KiB.
pub const MAX_HEADER_BYTES: usize = 16 * 1024;
/// Most header fields in a request; past it, 431.
pub const MAX_HEADERS: usize = 64;
/// Seconds a client has to send a request's head, from when the connection is ready for
/// it.
pub const HEADER_TIMEOUT_S: u64 = 10;
/// Seconds a client has to send a request's body once its head has arrived; past it, 408.
pub const BODY_TIMEOUT_S: u64 = 10;
/// A connection that moves no byte either way for this many seconds is closed (a client
/// that stops reading its responses, or stops sending).
pub const IDLE_TIMEOUT_S: u64 = 30;
/// The longest a connection may stay open, seconds, busy or not (a client trickling
/// bytes to stay under the idle timeout).
pub const MAX_CONNECTION_S: u64 = 300;
/// Most connections open at once; one past it is closed on arrival.
pub const MAX_CONNECTIONS: usize = 1024;
/// Most connections open at once from one address (a browser opens up to 6 per host; a
/// lab of machines behind one NAT address shares it).
pub const MAX_CONNECTIONS_PER_ADDRESS: usize = 64;
/// Seconds open connections get to finish their requests when the server shuts down.
pub const SHUTDOWN_GRACE_S: u64 = 5;
/// Most participants one network address may create within [`JOIN_WINDOW_S`] (our
/// choice: a lab's machines start a participant every few minutes each; a script
/// flooding the database with participants, or fishing for a condition, is stopped).
pub const MAX_JOINS_PER_ADDRESS: usize = 60;
/// The window of [`MAX_JOINS_PER_ADDRESS`], seconds.
pub const JOIN_WINDOW_S: u64 = 60;
/// Largest count accepted as an answer.
pub const MAX_COUNT: u32 = 10_000;
/// Largest display or decode time accepted from the page, in milliseconds.
pub const MAX_REPORTED_MS: f64 = 600_000.0;

const INDEX_HTML: &str = include_str!("../web/index.html");
const APP_JS: &str = include_str!("../web/app.js");
const STYLE_CSS: &str = include_str!("../web/style.css");

/// Whether `name` is a plain file name (no separators, no `..`, no hidden files).
pub fn is_safe_file_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

struct State {
    manifest: Manifest,
    dir: PathBuf,
    db: Mutex<Responses>,
    /// The byte length every image is served at (see [`padded_png`]).
    image_bytes: usize,
    /// When each address created its recent participants.
    joins: Mutex<HashMap<IpAddr, Vec<Instant>>>,
    /// Open connections per address.
    connections: Mutex<HashMap<IpAddr, usize>>,
}

/// A running server.
pub struct Running {
    addr: SocketAddr,
    stop: tokio::sync::watch::Sender<bool>,
    thread: Option<JoinHandle<Result<(), Error>>>,
}

impl Running {
    /// The address it listens on (with the real port when bound to port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Blocks until the server stops; an error if it stopped because it failed.
    pub fn wait(mut self) -> Result<(), Error> {
        self.join()
    }

    /// Stops accepting connections, lets open ones finish their requests (at most
    /// [`SHUTDOWN_GRACE_S`]) and waits for the server to stop.
    pub fn shutdown(mut self) -> Result<(), Error> {
        let _ = self.stop.send(true);
        self.join()
    }

    fn join(&mut self) -> Result<(), Error> {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(Error::Serve {
                addr: self.addr.to_string(),
                message: "the server's thread panicked".into(),
            }),
            None => Ok(()),
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.stop.send(true);
        let _ = self.join();
    }
}

/// Starts serving the study folder `dir` on `bind`.
pub fn serve(dir: &Path, bind: SocketAddr) -> Result<Running, Error> {
    let serve_error = |message: String| Error::Serve {
        addr: bind.to_string(),
        message,
    };
    let manifest = Manifest::load(dir)?;
    let db = Responses::open(&dir.join(DATABASE_FILE))?;
    // Bound here, so that a port in use is an error of this call.
    let listener = std::net::TcpListener::bind(bind).map_err(|e| serve_error(e.to_string()))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| serve_error(e.to_string()))?;
    let addr = listener
        .local_addr()
        .map_err(|e| serve_error(e.to_string()))?;
    // Every image is served padded to one length: the longest file plus a padding
    // chunk's 12 bytes of framing, so that each has room for one.
    let mut longest = 0;
    for img in &manifest.images {
        let path = dir.join(IMAGES_DIR).join(&img.file);
        let len = std::fs::metadata(&path).map_err(|e| Error::Io {
            path: path.clone(),
            source: e,
        })?;
        longest = longest.max(len.len() as usize);
    }
    let state = Arc::new(State {
        image_bytes: longest + PNG_CHUNK_FRAMING,
        joins: Mutex::new(HashMap::new()),
        connections: Mutex::new(HashMap::new()),
        manifest,
        dir: dir.to_path_buf(),
        db: Mutex::new(db),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(WORKERS)
        .max_blocking_threads(BLOCKING_THREADS)
        // Named by port (Linux keeps 15 bytes of a name), so that each server's threads
        // can be told apart.
        .thread_name(format!("study-{}", addr.port()))
        .enable_all()
        .build()
        .map_err(|e| serve_error(format!("cannot start the server's threads: {e}")))?;
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let thread = std::thread::Builder::new()
        .name("attend-study-accept".into())
        .spawn(move || runtime.block_on(accept(listener, state, stopped)))
        .map_err(|e| serve_error(format!("cannot start the server's thread: {e}")))?;
    Ok(Running {
        addr,
        stop,
        thread: Some(thread),
    })
}

/// Whether an error from `accept` concerns only the connection being accepted or a
/// momentary shortage (descriptors, buffers), after which accepting can go on.
fn accept_error_is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        e.kind(),
        ConnectionAborted
            | ConnectionReset
            | ConnectionRefused
            | Interrupted
            | WouldBlock
            | TimedOut
    ) || matches!(
        e.raw_os_error(),
        // EMFILE, ENFILE, ENOBUFS, ENOMEM (Linux numbering; elsewhere never matched).
        Some(24 | 23 | 105 | 12)
    )
}

/// Accepts connections until told to stop, then gives open ones [`SHUTDOWN_GRACE_S`] to
/// finish.
async fn accept(
    listener: std::net::TcpListener,
    state: Arc<State>,
    mut stopped: tokio::sync::watch::Receiver<bool>,
) -> Result<(), Error> {
    let addr = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    let listener = tokio::net::TcpListener::from_std(listener).map_err(|e| Error::Serve {
        addr: addr.clone(),
        message: e.to_string(),
    })?;
    let open = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    let mut connections = tokio::task::JoinSet::new();
    loop {
        tokio::select! {
            _ = stopped.changed() => break,
            // Reap finished connections as they end, so the set stays small.
            Some(_) = connections.join_next(), if !connections.is_empty() => {}
            accepted = listener.accept() => {
                let (stream, peer) = match accepted {
                    Ok(a) => a,
                    Err(e) if accept_error_is_transient(&e) => {
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                    Err(e) => {
                        return Err(Error::Serve { addr, message: format!("accepting connections failed: {e}") });
                    }
                };
                let Ok(permit) = Arc::clone(&open).try_acquire_owned() else {
                    continue; // over the cap: dropped, so closed at once
                };
                let Some(slot) = AddressSlot::take(&state, peer.ip()) else {
                    continue;
                };
                connections.spawn(connection(stream, peer, Arc::clone(&state), stopped.clone(), (permit, slot)));
            }
        }
    }
    let grace = Duration::from_secs(SHUTDOWN_GRACE_S);
    let _ = tokio::time::timeout(grace + Duration::from_secs(1), async {
        while connections.join_next().await.is_some() {}
    })
    .await;
    connections.abort_all();
    Ok(())
}

/// One connection's place in the per-address count, given back when it closes.
struct AddressSlot {
    state: Arc<State>,
    ip: IpAddr,
}

impl AddressSlot {
    fn take(state: &Arc<State>, ip: IpAddr) -> Option<AddressSlot> {
        let mut open = state.connections.lock().unwrap_or_else(|p| p.into_inner());
        let n = open.entry(ip).or_default();
        if *n >= MAX_CONNECTIONS_PER_ADDRESS {
            return None;
        }
        *n += 1;
        Some(AddressSlot {
            state: Arc::clone(state),
            ip,
        })
    }
}

impl Drop for AddressSlot {
    fn drop(&mut self) {
        let mut open = self
            .state
            .connections
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        if let Some(n) = open.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.ip);
            }
        }
    }
}

/// A stream that notes when it last moved a byte, for the idle timeout.
struct Watched<T> {
    inner: T,
    start: Instant,
    /// Milliseconds from `start` to the last byte read or written.
    last: Arc<AtomicU64>,
}

impl<T> Watched<T> {
    fn touch(&self) {
        self.last
            .store(self.start.elapsed().as_millis() as u64, Ordering::Relaxed);
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Watched<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.touch();
        }
        r
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Watched<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.touch();
        }
        r
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Serves one connection until it ends, idles past [`IDLE_TIMEOUT_S`], outlives
/// [`MAX_CONNECTION_S`], or the server stops (then it finishes what it is answering).
async fn connection<G>(
    stream: tokio::net::TcpStream,
    peer: SocketAddr,
    state: Arc<State>,
    mut stopped: tokio::sync::watch::Receiver<bool>,
    _held: G,
) {
    let last = Arc::new(AtomicU64::new(0));
    let start = Instant::now();
    let io = hyper_util::rt::TokioIo::new(Watched {
        inner: stream,
        start,
        last: Arc::clone(&last),
    });
    let service = hyper::service::service_fn(move |request| {
        let state = Arc::clone(&state);
        async move { Ok::<_, Infallible>(handle(state, peer, request).await) }
    });
    let conn = hyper::server::conn::http1::Builder::new()
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(Duration::from_secs(HEADER_TIMEOUT_S))
        .max_header_size(MAX_HEADER_BYTES)
        .max_headers(MAX_HEADERS)
        .serve_connection(io, service);
    let mut conn = std::pin::pin!(conn);
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let idle = Duration::from_secs(IDLE_TIMEOUT_S);
    let lifetime = Duration::from_secs(MAX_CONNECTION_S);
    loop {
        tokio::select! {
            _ = conn.as_mut() => return,
            _ = tick.tick() => {
                let quiet = start.elapsed().saturating_sub(Duration::from_millis(last.load(Ordering::Relaxed)));
                if quiet > idle || start.elapsed() > lifetime {
                    return; // dropping the connection closes it
                }
            }
            _ = stopped.changed() => {
                conn.as_mut().graceful_shutdown();
                let _ = tokio::time::timeout(Duration::from_secs(SHUTDOWN_GRACE_S), conn.as_mut()).await;
                return;
            }
        }
    }
}

struct Reply {
    status: u16,
    content_type: &'static str,
    body: Vec<u8>,
    /// The methods the path takes (a 405's `Allow` header).
    allow: Option<&'static str>,
}

fn json_reply(status: u16, v: Value) -> Reply {
    Reply {
        status,
        content_type: "application/json",
        body: serde_json::to_vec(&v).expect("JSON values serialise"),
        allow: None,
    }
}

fn error(status: u16, message: impl std::fmt::Display) -> Reply {
    json_reply(status, json!({ "error": message.to_string() }))
}

/// A 405 naming the methods the path takes.
fn not_allowed(allow: &'static str) -> Reply {
    Reply {
        allow: Some(allow),
        ..error(405, format!("method not allowed (this path takes {allow})"))
    }
}

/// The security headers every reply carries.
const REPLY_HEADERS: [(&str, &str); 6] = [
    ("Cache-Control", "no-store"),
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
    ("X-Frame-Options", "DENY"),
    ("Server", "attend"),
    (
        "Content-Security-Policy",
        "default-src 'self'; img-src 'self'; style-src 'self'; script-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'",
    ),
];

/// What a request is, once its head is read: what `route` needs, without the stream.
struct Asked {
    method: Method,
    path: String,
    peer: SocketAddr,
    user_agent: String,
}

async fn handle(
    state: Arc<State>,
    peer: SocketAddr,
    request: Request<Incoming>,
) -> Response<Full<Bytes>> {
    let (parts, body) = request.into_parts();
    let asked = Asked {
        path: parts.uri.path().to_string(),
        method: parts.method,
        peer,
        user_agent: parts
            .headers
            .get(USER_AGENT)
            .map(|v| {
                String::from_utf8_lossy(v.as_bytes())
                    .chars()
                    .take(MAX_USER_AGENT_CHARS)
                    .collect()
            })
            .unwrap_or_default(),
    };
    // Only a route that takes a body reads one; any other body is left unread, and the
    // connection is closed after the reply instead of draining it.
    let body = if asked.method == Method::POST && takes_body(&asked.path) {
        Some(read_body(&parts.headers, body).await)
    } else {
        None
    };
    let reply = tokio::task::spawn_blocking(move || route(&state, &asked, body))
        .await
        .unwrap_or_else(|_| error(500, "internal error"));
    let mut response = Response::new(Full::new(Bytes::from(reply.body)));
    *response.status_mut() =
        StatusCode::from_u16(reply.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let headers = response.headers_mut();
    headers.insert(CONTENT_TYPE, HeaderValue::from_static(reply.content_type));
    for (k, v) in REPLY_HEADERS {
        headers.insert(k, HeaderValue::from_static(v));
    }
    if let Some(allow) = reply.allow {
        headers.insert("Allow", HeaderValue::from_static(allow));
    }
    response
}

/// Whether a POST to `path` is one the API answers (and so reads its body).
fn takes_body(path: &str) -> bool {
    let segments: Vec<&str> = path.split('/').skip(1).collect();
    matches!(segments.as_slice(), ["api", "participants", ..])
}

async fn read_body(headers: &HeaderMap, body: Incoming) -> Result<Value, Reply> {
    // The media type exactly (parameters such as charset aside).
    let json = headers.get(CONTENT_TYPE).is_some_and(|v| {
        v.to_str()
            .ok()
            .and_then(|t| t.split(';').next())
            .is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
    });
    if !json {
        return Err(error(415, "expected Content-Type: application/json"));
    }
    let declared = headers
        .get(CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if declared.is_some_and(|n| n > MAX_BODY_BYTES as u64) {
        return Err(error(413, format!("body over {MAX_BODY_BYTES} bytes")));
    }
    let collected = tokio::time::timeout(
        Duration::from_secs(BODY_TIMEOUT_S),
        Limited::new(body, MAX_BODY_BYTES).collect(),
    )
    .await;
    let body = match collected {
        Err(_) => {
            return Err(error(
                408,
                format!("the body did not arrive within {BODY_TIMEOUT_S} s"),
            ));
        }
        Ok(Err(e))
            if e.downcast_ref::<http_body_util::LengthLimitError>()
                .is_some() =>
        {
            return Err(error(413, format!("body over {MAX_BODY_BYTES} bytes")));
        }
        Ok(Err(e)) => return Err(error(400, format!("cannot read the body: {e}"))),
        Ok(Ok(b)) => b.to_bytes(),
    };
    let StrictJson(v) =
        serde_json::from_slice(&body).map_err(|e| error(400, format!("malformed JSON: {e}")))?;
    if !v.is_object() {
        return Err(error(400, "expected a JSON object"));
    }
    Ok(v)
}

/// A JSON value in which no object repeats a key: `{"consent":false,"consent":true}`
/// is refused instead of taking the last (which a proxy or a log reading the first would
/// see otherwise).
struct StrictJson(Value);

impl<'de> Deserialize<'de> for StrictJson {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = StrictJson;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON value")
            }
            fn visit_bool<E>(self, v: bool) -> Result<StrictJson, E> {
                Ok(StrictJson(Value::Bool(v)))
            }
            fn visit_i64<E>(self, v: i64) -> Result<StrictJson, E> {
                Ok(StrictJson(v.into()))
            }
            fn visit_u64<E>(self, v: u64) -> Result<StrictJson, E> {
                Ok(StrictJson(v.into()))
            }
            fn visit_f64<E>(self, v: f64) -> Result<StrictJson, E> {
                Ok(StrictJson(
                    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number),
                ))
            }
            fn visit_str<E>(self, v: &str) -> Result<StrictJson, E> {
                Ok(StrictJson(Value::String(v.to_string())))
            }
            fn visit_string<E>(self, v: String) -> Result<StrictJson, E> {
                Ok(StrictJson(Value::String(v)))
            }
            fn visit_unit<E>(self) -> Result<StrictJson, E> {
                Ok(StrictJson(Value::Null))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<StrictJson, A::Error> {
                let mut items = Vec::new();
                while let Some(StrictJson(v)) = seq.next_element()? {
                    items.push(v);
                }
                Ok(StrictJson(Value::Array(items)))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<StrictJson, A::Error> {
                let mut object = serde_json::Map::new();
                while let Some(key) = map.next_key::<String>()? {
                    if object.contains_key(&key) {
                        return Err(serde::de::Error::custom(format!("duplicate key \"{key}\"")));
                    }
                    let StrictJson(v) = map.next_value()?;
                    object.insert(key, v);
                }
                Ok(StrictJson(Value::Object(object)))
            }
        }
        d.deserialize_any(Visitor)
    }
}

fn parse<T: for<'de> Deserialize<'de>>(v: Value) -> Result<T, Reply> {
    serde_json::from_value(v).map_err(|e| error(400, e))
}

fn route(state: &State, asked: &Asked, body: Option<Result<Value, Reply>>) -> Reply {
    let segments: Vec<&str> = asked.path.split('/').skip(1).collect();
    let get = asked.method == Method::GET || asked.method == Method::HEAD;
    let post = asked.method == Method::POST;
    let body = || body.unwrap_or_else(|| Err(error(400, "expected a body")));
    let page = |content_type, body: &str| Reply {
        status: 200,
        content_type,
        body: body.as_bytes().to_vec(),
        allow: None,
    };
    match segments.as_slice() {
        [""] | ["index.html"] if get => page("text/html; charset=utf-8", INDEX_HTML),
        ["app.js"] if get => page("text/javascript; charset=utf-8", APP_JS),
        ["style.css"] if get => page("text/css; charset=utf-8", STYLE_CSS),
        ["api", "study"] if get => study_info(state),
        ["api", "participants"] if post => match body() {
            Ok(body) => create(state, asked, body),
            Err(r) => r,
        },
        ["api", "participants", id] if get => participant(state, id),
        ["api", "participants", id, "images", slot] if get => participant_image(state, id, slot),
        ["api", "participants", id, rest @ ..] if post => {
            if !design::is_participant_id(id) {
                return error(404, "no such participant");
            }
            let body = match body() {
                Ok(b) => b,
                Err(r) => return r,
            };
            answer(state, id, rest, body)
        }
        [""]
        | ["index.html"]
        | ["app.js"]
        | ["style.css"]
        | ["api", "study"]
        | ["api", "participants", _]
        | ["api", "participants", _, "images", _] => not_allowed("GET, HEAD"),
        ["api", "participants"] | ["api", "participants", _, ..] => not_allowed("POST"),
        ["api", ..] => error(404, "not found"),
        _ => error(404, "not found"),
    }
}

/// Bytes a PNG chunk adds around its data: length, type, CRC.
const PNG_CHUNK_FRAMING: usize = 12;

/// Which of a participant's images a slot names: a trial's ("1", "2") or one side of a
/// forced choice ("1-left" … "2-right"); none names a quality level or a manifest
/// position, and each is served only at the stage that shows it, so that neither the
/// URLs nor the API tell a participant (or a script) the condition before it is over.
fn slot_image<'a>(state: &'a State, rec: &Record, slot: &str) -> Option<&'a str> {
    let study = &state.manifest.study;
    let p = &rec.participant;
    let (scene_pos, level) = match (slot, rec.stage()) {
        ("1", Stage::Trial(1)) => (1u8, &p.first_level),
        ("2", Stage::Trial(2)) => (2, &p.second_level),
        (side, Stage::Forced(n)) => {
            let left = match side.strip_prefix(&format!("{n}-"))? {
                "left" => true,
                "right" => false,
                _ => return None,
            };
            let [high, low] = &study.forced_choice;
            let high_left = p.high_left[n as usize - 1];
            (n, if left == high_left { high } else { low })
        }
        _ => return None,
    };
    let scene = &study.scene_for(scene_pos).name;
    state
        .manifest
        .images
        .iter()
        .find(|i| &i.scene == scene && &i.level == level)
        .map(|i| i.file.as_str())
}

/// Participant `id`'s record, or the reply that says there is none.
fn record_of(state: &State, id: &str) -> Result<Record, Reply> {
    if !design::is_participant_id(id) {
        return Err(error(404, "no such participant"));
    }
    let db = state.db.lock().unwrap_or_else(|p| p.into_inner());
    match db.record(id) {
        Ok(Some(r)) => Ok(r),
        Ok(None) => Err(error(404, "no such participant")),
        Err(e) => Err(error(500, e)),
    }
}

fn participant_image(state: &State, id: &str, slot: &str) -> Reply {
    let rec = match record_of(state, id) {
        Ok(r) => r,
        Err(reply) => return reply,
    };
    let Some(file) = slot_image(state, &rec, slot) else {
        return error(404, "not found");
    };
    match std::fs::read(state.dir.join(IMAGES_DIR).join(file)) {
        Ok(bytes) => match padded_png(bytes, state.image_bytes) {
            Some(body) => Reply {
                status: 200,
                content_type: "image/png",
                body,
                allow: None,
            },
            None => error(500, "an image changed after the server started"),
        },
        Err(_) => error(404, "not found"),
    }
}

/// `png` grown to exactly `len` bytes by a private ancillary chunk (`paDd`: ancillary,
/// private, safe to copy — decoders skip it) before IEND, so that every image of a study
/// has the same size and a transfer's length does not tell HQ from LQ. `None` when the
/// file is not a PNG ending in IEND or has no room for the chunk.
fn padded_png(mut png: Vec<u8>, len: usize) -> Option<Vec<u8>> {
    const IEND: usize = 12;
    if png.len() < 8 + IEND || &png[png.len() - 8..png.len() - 4] != b"IEND" {
        return None;
    }
    let data = len.checked_sub(png.len() + PNG_CHUNK_FRAMING)?;
    let mut chunk = Vec::with_capacity(data + PNG_CHUNK_FRAMING);
    chunk.extend((data as u32).to_be_bytes());
    chunk.extend(b"paDd");
    chunk.resize(8 + data, 0);
    let crc = crc32fast::hash(&chunk[4..]);
    chunk.extend(crc.to_be_bytes());
    let at = png.len() - IEND;
    png.splice(at..at, chunk);
    Some(png)
}

fn study_info(state: &State) -> Reply {
    let s = &state.manifest.study;
    json_reply(
        200,
        json!({
            "title": s.title,
            "consent": s.consent,
            "instruction": s.instruction,
            "task": s.task,
            "object": s.object,
            "display_ms": s.display_seconds * 1000.0,
            "fixation_ms": s.fixation_seconds * 1000.0,
        }),
    )
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NewParticipant {
    consent: bool,
    #[serde(default)]
    screen: Option<Screen>,
}

fn create(state: &State, asked: &Asked, body: Value) -> Reply {
    let new: NewParticipant = match parse(body) {
        Ok(n) => n,
        Err(r) => return r,
    };
    if !new.consent {
        return error(400, "consent is required to take part");
    }
    {
        let window = Duration::from_secs(JOIN_WINDOW_S);
        let now = Instant::now();
        let mut joins = state.joins.lock().unwrap_or_else(|p| p.into_inner());
        joins.retain(|_, times| {
            times.retain(|t| now.duration_since(*t) < window);
            !times.is_empty()
        });
        let times = joins.entry(asked.peer.ip()).or_default();
        if times.len() >= MAX_JOINS_PER_ADDRESS {
            return error(
                429,
                format!(
                    "this address created {MAX_JOINS_PER_ADDRESS} participants in the last {JOIN_WINDOW_S} s: try again later"
                ),
            );
        }
        times.push(now);
    }
    let mut screen = new.screen.unwrap_or_default();
    if !(screen.pixel_ratio.is_finite() && (0.0..=16.0).contains(&screen.pixel_ratio)) {
        screen.pixel_ratio = 0.0;
    }
    screen.width = screen.width.min(100_000);
    screen.height = screen.height.min(100_000);
    let agent = asked.user_agent.clone();
    let id = design::new_participant_id();
    let mut db = state.db.lock().unwrap_or_else(|p| p.into_inner());
    match db.create_participant(
        &state.manifest.study,
        &id,
        design::random_u64(),
        &agent,
        &screen,
    ) {
        Ok(p) => json_reply(201, json!({ "id": p.id })),
        Err(e) => error(500, e),
    }
}

fn participant(state: &State, id: &str) -> Reply {
    let rec = match record_of(state, id) {
        Ok(r) => r,
        Err(reply) => return reply,
    };
    let p = &rec.participant;
    // Only what the current stage shows: a trial's image at that trial, a forced
    // choice's pair at that choice.
    let url = |slot: String| {
        slot_image(state, &rec, &slot)
            .map(|_| Value::String(format!("/api/participants/{}/images/{slot}", p.id)))
            .unwrap_or(Value::Null)
    };
    let images: Vec<Value> = [1u8, 2].iter().map(|pos| url(pos.to_string())).collect();
    let forced: Vec<Value> = [1u8, 2]
        .iter()
        .map(|pos| match rec.stage() {
            Stage::Forced(n) if n == *pos => json!({
                "left": url(format!("{pos}-left")),
                "right": url(format!("{pos}-right")),
            }),
            _ => Value::Null,
        })
        .collect();
    let (stage, position) = match rec.stage() {
        Stage::Trial(n) => ("trial", n),
        Stage::Questionnaire => ("questionnaire", 0),
        Stage::Forced(n) => ("forced", n),
        Stage::Done => ("done", 0),
    };
    json_reply(
        200,
        json!({
            "id": p.id,
            "stage": stage,
            "position": position,
            "images": images,
            "forced": forced,
            "exposures": rec.exposures,
        }),
    )
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TrialBody {
    count: Option<u32>,
    display_ms: f64,
    frames: u32,
    decode_ms: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ForcedBody {
    side: String,
}

fn position(s: &str) -> Option<u8> {
    match s {
        "1" => Some(1),
        "2" => Some(2),
        _ => None,
    }
}

fn refused(r: Refusal) -> Reply {
    match r {
        Refusal::UnknownParticipant => error(404, r),
        Refusal::AlreadyAnswered | Refusal::OutOfOrder(_) => error(409, r),
        Refusal::Database(e) => error(500, e),
    }
}

fn one_of(field: &str, v: &str, allowed: &[&str]) -> Result<(), Reply> {
    if allowed.contains(&v) {
        Ok(())
    } else {
        Err(error(
            400,
            format!("{field} = {v:?}: expected one of {}", allowed.join(", ")),
        ))
    }
}

fn check_questionnaire(q: &Questionnaire) -> Result<(), Reply> {
    if q.age.is_some_and(|a| a > 130) {
        return Err(error(400, "age: expected years from 0 to 130"));
    }
    one_of("sex", &q.sex, &["female", "male", "other", "unsaid"])?;
    one_of(
        "cg_experience",
        &q.cg_experience,
        &["none", "basic", "intermediate", "expert"],
    )?;
    one_of("noticed", &q.noticed, &["yes", "no", "unsure"])?;
    one_of("better", &q.better, &["first", "second", "same", "unsure"])?;
    for (k, v) in [
        ("quality_first", q.quality_first),
        ("quality_second", q.quality_second),
    ] {
        if !(1..=5).contains(&v) {
            return Err(error(400, format!("{k} = {v}: expected 1 to 5")));
        }
    }
    if q.remarks.chars().count() > MAX_REMARKS_CHARS {
        return Err(error(
            400,
            format!("remarks: longer than {MAX_REMARKS_CHARS} characters"),
        ));
    }
    Ok(())
}

fn answer(state: &State, id: &str, rest: &[&str], body: Value) -> Reply {
    let study = &state.manifest.study;
    let mut db = state.db.lock().unwrap_or_else(|p| p.into_inner());
    let rec = match db.record(id) {
        Ok(Some(r)) => r,
        Ok(None) => return error(404, "no such participant"),
        Err(e) => return error(500, e),
    };
    let level_at = |pos: u8| {
        if pos == 1 {
            rec.participant.first_level.clone()
        } else {
            rec.participant.second_level.clone()
        }
    };
    let result = match rest {
        ["exposures", p] => {
            let Some(p) = position(p) else {
                return error(404, "not found");
            };
            return match db.record_exposure(id, p) {
                Ok(n) => json_reply(200, json!({ "exposures": n })),
                Err(r) => refused(r),
            };
        }
        ["trials", p] => {
            let Some(p) = position(p) else {
                return error(404, "not found");
            };
            let t: TrialBody = match parse(body) {
                Ok(t) => t,
                Err(r) => return r,
            };
            for (k, v) in [("display_ms", t.display_ms), ("decode_ms", t.decode_ms)] {
                if !(v.is_finite() && (0.0..=MAX_REPORTED_MS).contains(&v)) {
                    return error(
                        400,
                        format!("{k} = {v}: expected milliseconds from 0 to {MAX_REPORTED_MS}"),
                    );
                }
            }
            match (&study.task, t.count) {
                (Task::Count, None) => return error(400, "count: required in a counting task"),
                (Task::Count, Some(c)) if c > MAX_COUNT => {
                    return error(400, format!("count = {c}: expected 0 to {MAX_COUNT}"));
                }
                (Task::Free, Some(_)) => return error(400, "count: not asked in free viewing"),
                _ => {}
            }
            if t.frames > 1_000_000 {
                return error(400, "frames: expected at most 1000000");
            }
            db.record_trial(
                id,
                &Trial {
                    position: p,
                    scene: study.scene_for(p).name.clone(),
                    level: level_at(p),
                    count: t.count,
                    display_ms: t.display_ms,
                    frames: t.frames,
                    decode_ms: t.decode_ms,
                    exposures: 0,
                },
            )
        }
        ["questionnaire"] => {
            let q: Questionnaire = match parse(body) {
                Ok(q) => q,
                Err(r) => return r,
            };
            if let Err(r) = check_questionnaire(&q) {
                return r;
            }
            db.record_questionnaire(id, &q)
        }
        ["forced", p] => {
            let Some(p) = position(p) else {
                return error(404, "not found");
            };
            let f: ForcedBody = match parse(body) {
                Ok(f) => f,
                Err(r) => return r,
            };
            let left = match f.side.as_str() {
                "left" => true,
                "right" => false,
                other => return error(400, format!("side = {other:?}: expected left or right")),
            };
            let [high, low] = &study.forced_choice;
            let high_left = rec.participant.high_left[p as usize - 1];
            let chosen = if left == high_left { high } else { low };
            let shown = level_at(p);
            let correct = study.forced_choice_answer(&shown) == chosen;
            db.record_forced(
                id,
                &ForcedChoice {
                    position: p,
                    shown_level: shown,
                    chosen_level: chosen.clone(),
                    correct,
                },
            )
        }
        _ => return error(404, "not found"),
    };
    drop(db);
    match result {
        Ok(()) => participant(state, id),
        Err(r) => refused(r),
    }
}
