//! The study server: the participant's pages, the images and a small JSON API over
//! HTTP/1.1, answers stored in the study's SQLite database.
//!
//! Safety: it binds loopback unless told otherwise; it serves only its built-in pages and
//! the images the manifest lists, addressed by number (so no path from a request ever
//! reaches the file system, and image URLs do not reveal their quality level); request
//! bodies are limited to [`MAX_BODY_BYTES`], parsed strictly and range-checked.
//!
//! API (all JSON):
//! * `GET /api/study`: the texts and timings of the study.
//! * `POST /api/participants` `{"consent": true, "screen": {...}}` → `{"id": ...}`.
//! * `GET /api/participants/ID`: where the participant is, with the URLs they need.
//! * `POST /api/participants/ID/exposures/P`: image P is going up.
//! * `POST /api/participants/ID/trials/P` `{"count", "display_ms", "frames", "decode_ms"}`.
//! * `POST /api/participants/ID/questionnaire` `{...}`.
//! * `POST /api/participants/ID/forced/P` `{"side": "left" | "right"}`.

use std::io::Read;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use serde::Deserialize;
use serde_json::{Value, json};
use tiny_http::{Header, Method, Request, Response};

use crate::Error;
use crate::config::Task;
use crate::db::{ForcedChoice, Questionnaire, Refusal, Responses, Screen, Stage, Trial};
use crate::design;
use crate::manifest::{DATABASE_FILE, IMAGES_DIR, Manifest};

/// Largest request body accepted, in bytes.
pub const MAX_BODY_BYTES: usize = 16 * 1024;
/// Longest free-text answer, in characters.
pub const MAX_REMARKS_CHARS: usize = 2000;
/// Longest user-agent string stored, in characters.
pub const MAX_USER_AGENT_CHARS: usize = 512;
/// Threads answering requests.
pub const WORKERS: usize = 4;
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
}

/// A running server.
pub struct Running {
    server: Arc<tiny_http::Server>,
    addr: SocketAddr,
    workers: Vec<JoinHandle<()>>,
}

impl Running {
    /// The address it listens on (with the real port when bound to port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Blocks until the server stops.
    pub fn wait(mut self) {
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }

    /// Stops accepting requests and waits for the workers.
    pub fn shutdown(mut self) {
        for _ in 0..self.workers.len() {
            self.server.unblock();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// Starts serving the study folder `dir` on `bind`.
pub fn serve(dir: &Path, bind: SocketAddr) -> Result<Running, Error> {
    let manifest = Manifest::load(dir)?;
    let db = Responses::open(&dir.join(DATABASE_FILE))?;
    let server = tiny_http::Server::http(bind).map_err(|e| Error::Serve {
        addr: bind.to_string(),
        message: e.to_string(),
    })?;
    let addr = server.server_addr().to_ip().ok_or_else(|| Error::Serve {
        addr: bind.to_string(),
        message: "not an IP socket".into(),
    })?;
    let server = Arc::new(server);
    let state = Arc::new(State {
        manifest,
        dir: dir.to_path_buf(),
        db: Mutex::new(db),
    });
    let workers = (0..WORKERS)
        .map(|_| {
            let server = Arc::clone(&server);
            let state = Arc::clone(&state);
            std::thread::spawn(move || {
                while let Ok(request) = server.recv() {
                    handle(&state, request);
                }
            })
        })
        .collect();
    Ok(Running {
        server,
        addr,
        workers,
    })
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

fn handle(state: &State, mut request: Request) {
    let reply = route(state, &mut request);
    let mut response = Response::from_data(reply.body).with_status_code(reply.status);
    for (k, v) in [
        ("Content-Type", reply.content_type),
        ("Cache-Control", "no-store"),
        ("X-Content-Type-Options", "nosniff"),
        ("Referrer-Policy", "no-referrer"),
        ("X-Frame-Options", "DENY"),
        // Instead of the HTTP library's banner (its name and language).
        ("Server", "attend"),
        (
            "Content-Security-Policy",
            "default-src 'self'; img-src 'self'; style-src 'self'; script-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'",
        ),
    ]
    .into_iter()
    .chain(reply.allow.map(|a| ("Allow", a)))
    {
        response.add_header(
            Header::from_bytes(k.as_bytes(), v.as_bytes()).expect("static headers are valid"),
        );
    }
    let _ = request.respond(response);
}

fn read_body(request: &mut Request) -> Result<Value, Reply> {
    // The media type exactly (parameters such as charset aside).
    let json = request.headers().iter().any(|h| {
        h.field.equiv("Content-Type")
            && h.value
                .as_str()
                .split(';')
                .next()
                .is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
    });
    if !json {
        return Err(error(415, "expected Content-Type: application/json"));
    }
    if request.body_length().is_some_and(|n| n > MAX_BODY_BYTES) {
        return Err(error(413, format!("body over {MAX_BODY_BYTES} bytes")));
    }
    let mut body = Vec::new();
    request
        .as_reader()
        .take(MAX_BODY_BYTES as u64 + 1)
        .read_to_end(&mut body)
        .map_err(|e| error(400, e))?;
    if body.len() > MAX_BODY_BYTES {
        return Err(error(413, format!("body over {MAX_BODY_BYTES} bytes")));
    }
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

fn route(state: &State, request: &mut Request) -> Reply {
    let url = request.url().to_string();
    let path = url.split(['?', '#']).next().unwrap_or("");
    let segments: Vec<&str> = path.split('/').skip(1).collect();
    let method = request.method().clone();
    let get = method == Method::Get || method == Method::Head;
    let post = method == Method::Post;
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
        ["images", name] if get => image(state, name),
        ["api", "study"] if get => study_info(state),
        ["api", "participants"] if post => match read_body(request) {
            Ok(body) => create(state, request, body),
            Err(r) => r,
        },
        ["api", "participants", id] if get => participant(state, id),
        ["api", "participants", id, rest @ ..] if post => {
            if !design::is_participant_id(id) {
                return error(404, "no such participant");
            }
            let body = match read_body(request) {
                Ok(b) => b,
                Err(r) => return r,
            };
            answer(state, id, rest, body)
        }
        [""]
        | ["index.html"]
        | ["app.js"]
        | ["style.css"]
        | ["images", _]
        | ["api", "study"]
        | ["api", "participants", _] => not_allowed("GET, HEAD"),
        ["api", "participants"] | ["api", "participants", _, ..] => not_allowed("POST"),
        ["api", ..] => error(404, "not found"),
        _ => error(404, "not found"),
    }
}

fn image(state: &State, name: &str) -> Reply {
    let Some(index) = name
        .strip_suffix(".png")
        .filter(|n| !n.is_empty() && n.len() <= 6 && n.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|n| n.parse::<usize>().ok())
    else {
        return error(404, "not found");
    };
    let Some(img) = state.manifest.images.get(index) else {
        return error(404, "not found");
    };
    match std::fs::read(state.dir.join(IMAGES_DIR).join(&img.file)) {
        Ok(bytes) => Reply {
            status: 200,
            content_type: "image/png",
            body: bytes,
            allow: None,
        },
        Err(_) => error(404, "not found"),
    }
}

fn image_url(state: &State, scene: &str, level: &str) -> String {
    let i = state
        .manifest
        .images
        .iter()
        .position(|i| i.scene == scene && i.level == level)
        .expect("the manifest was checked to hold every image the study needs");
    format!("/images/{i}.png")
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

fn create(state: &State, request: &Request, body: Value) -> Reply {
    let new: NewParticipant = match parse(body) {
        Ok(n) => n,
        Err(r) => return r,
    };
    if !new.consent {
        return error(400, "consent is required to take part");
    }
    let mut screen = new.screen.unwrap_or_default();
    if !(screen.pixel_ratio.is_finite() && (0.0..=16.0).contains(&screen.pixel_ratio)) {
        screen.pixel_ratio = 0.0;
    }
    screen.width = screen.width.min(100_000);
    screen.height = screen.height.min(100_000);
    let agent: String = request
        .headers()
        .iter()
        .find(|h| h.field.equiv("User-Agent"))
        .map(|h| {
            h.value
                .as_str()
                .chars()
                .take(MAX_USER_AGENT_CHARS)
                .collect()
        })
        .unwrap_or_default();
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
    if !design::is_participant_id(id) {
        return error(404, "no such participant");
    }
    let db = state.db.lock().unwrap_or_else(|p| p.into_inner());
    let rec = match db.record(id) {
        Ok(Some(r)) => r,
        Ok(None) => return error(404, "no such participant"),
        Err(e) => return error(500, e),
    };
    drop(db);
    let study = &state.manifest.study;
    let p = &rec.participant;
    let levels = [&p.first_level, &p.second_level];
    let images: Vec<String> = [1u8, 2]
        .iter()
        .map(|&pos| image_url(state, &study.scene_for(pos).name, levels[pos as usize - 1]))
        .collect();
    let forced: Vec<Value> = [1u8, 2]
        .iter()
        .map(|&pos| {
            let scene = &study.scene_for(pos).name;
            let [high, low] = &study.forced_choice;
            let (l, r) = if p.high_left[pos as usize - 1] {
                (high, low)
            } else {
                (low, high)
            };
            json!({ "left": image_url(state, scene, l), "right": image_url(state, scene, r) })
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
