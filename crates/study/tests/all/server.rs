//! The study server over real HTTP: the API in order, bad input, path traversal, sizes,
//! and resume — across a server restart, nothing answered is lost.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;

use attend_study::config::Study;
use attend_study::manifest::{Image, MANIFEST_FILE, MANIFEST_VERSION, Manifest, image_file_name};
use attend_study::server::{self, MAX_BODY_BYTES};
use serde_json::{Value, json};

/// A study folder in a temporary folder removed when the guard drops.
fn fixture(name: &str) -> tempfile::TempDir {
    let tmp = tempfile::Builder::new()
        .prefix(&format!("attend-server-{name}-"))
        .tempdir()
        .unwrap();
    let dir = tmp.path();
    std::fs::create_dir_all(dir.join("images")).unwrap();
    let study = Study::parse(
        "title = \"t\"\ndisplay_seconds = 0.5\n[[scenes]]\nname = \"a\"\nshot = \"a.toml\"\n[[scenes]]\nname = \"b\"\nshot = \"b.toml\"\n",
    )
    .unwrap();
    let mut images = Vec::new();
    for (k, (scene, level)) in study.images_needed().into_iter().enumerate() {
        let file = image_file_name(&scene, &level);
        // Contents that compress differently, so that the files' sizes differ.
        let img = image::RgbImage::from_fn(4 + k as u32, 3, |x, y| {
            image::Rgb([(x * 37 + y * 11 * k as u32) as u8, 20, (y * 91) as u8])
        });
        img.save(dir.join("images").join(&file)).unwrap();
        images.push(Image {
            scene,
            level,
            file,
            size: [4, 3],
            samples: 12,
            seconds: 0.0,
        });
    }
    // A file next to the study folder that must never be served.
    std::fs::write(dir.join("secret.txt"), "do not serve").unwrap();
    let manifest = Manifest {
        version: MANIFEST_VERSION,
        study,
        answers: vec![Some(5), Some(3)],
        images,
    };
    std::fs::write(dir.join(MANIFEST_FILE), manifest.to_json()).unwrap();
    tmp
}

fn start(dir: &Path) -> server::Running {
    server::serve(dir, "127.0.0.1:0".parse().unwrap()).unwrap()
}

struct Client {
    base: String,
}

impl Client {
    fn new(addr: SocketAddr) -> Client {
        Client {
            base: format!("http://{addr}"),
        }
    }

    fn get(&self, path: &str) -> (u16, Value) {
        let (status, body) = self.get_bytes(path);
        (status, serde_json::from_slice(&body).unwrap_or(Value::Null))
    }

    fn get_bytes(&self, path: &str) -> (u16, Vec<u8>) {
        let mut r = ureq::get(&format!("{}{path}", self.base))
            .config()
            .http_status_as_error(false)
            .build()
            .call()
            .unwrap();
        let status = r.status().as_u16();
        (status, r.body_mut().read_to_vec().unwrap_or_default())
    }

    fn post(&self, path: &str, body: Value) -> (u16, Value) {
        let mut r = ureq::post(&format!("{}{path}", self.base))
            .config()
            .http_status_as_error(false)
            .build()
            .send_json(&body)
            .unwrap();
        let status = r.status().as_u16();
        (status, r.body_mut().read_json().unwrap_or(Value::Null))
    }

    fn participant(&self) -> String {
        let (s, v) = self.post("/api/participants", json!({ "consent": true }));
        assert_eq!(s, 201, "{v}");
        v["id"].as_str().unwrap().to_string()
    }
}

/// Sends raw bytes (so no client library normalises the path) and returns the status
/// line and the body.
fn raw(addr: SocketAddr, request: &[u8]) -> (String, Vec<u8>) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(request).unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).unwrap();
    let text = String::from_utf8_lossy(&out).to_string();
    let status = text.lines().next().unwrap_or("").to_string();
    let body = match out.windows(4).position(|w| w == b"\r\n\r\n") {
        Some(i) => out[i + 4..].to_vec(),
        None => Vec::new(),
    };
    (status, body)
}

fn trial(count: u32) -> Value {
    json!({ "count": count, "display_ms": 500.0, "frames": 30, "decode_ms": 1.0 })
}

fn questionnaire() -> Value {
    json!({ "age": 30, "sex": "male", "cg_experience": "none", "noticed": "yes",
            "better": "first", "quality_first": 5, "quality_second": 2, "remarks": "" })
}

#[test]
fn a_participant_goes_through_in_order_and_answers_are_final() {
    let tmp = fixture("order");
    let dir = tmp.path();
    let running = start(dir);
    let c = Client::new(running.addr());
    let (s, info) = c.get("/api/study");
    assert_eq!(s, 200);
    assert_eq!(info["display_ms"], json!(500.0));
    let id = c.participant();
    let (s, state) = c.get(&format!("/api/participants/{id}"));
    assert_eq!(s, 200);
    assert_eq!(
        (state["stage"].as_str(), state["position"].as_u64()),
        (Some("trial"), Some(1))
    );
    // Only the first trial's image, at a URL naming the participant's slot (not a level
    // or a manifest position); it loads.
    assert_eq!(state["images"][1], Value::Null);
    assert_eq!(state["forced"], json!([null, null]));
    let url = state["images"][0].as_str().unwrap();
    assert_eq!(url, format!("/api/participants/{id}/images/1"));
    let r = ureq::get(&format!("{}{url}", c.base)).call().unwrap();
    assert_eq!(r.headers()["content-type"], "image/png");
    // Out of order: the questionnaire before the images.
    let (s, _) = c.post(
        &format!("/api/participants/{id}/questionnaire"),
        questionnaire(),
    );
    assert_eq!(s, 409);
    assert_eq!(
        c.post(&format!("/api/participants/{id}/exposures/1"), json!({}))
            .1["exposures"],
        json!(1)
    );
    assert_eq!(
        c.post(&format!("/api/participants/{id}/trials/1"), trial(5))
            .0,
        200
    );
    // Answers are final: the same trial again is refused and the first answer stays.
    assert_eq!(
        c.post(&format!("/api/participants/{id}/trials/1"), trial(9))
            .0,
        409
    );
    assert_eq!(
        c.post(&format!("/api/participants/{id}/trials/2"), trial(3))
            .0,
        200
    );
    assert_eq!(
        c.post(
            &format!("/api/participants/{id}/questionnaire"),
            questionnaire()
        )
        .0,
        200
    );
    let (s, state) = c.post(
        &format!("/api/participants/{id}/forced/1"),
        json!({ "side": "left" }),
    );
    assert_eq!((s, state["stage"].as_str()), (200, Some("forced")));
    let (_, state) = c.post(
        &format!("/api/participants/{id}/forced/2"),
        json!({ "side": "right" }),
    );
    assert_eq!(state["stage"], json!("done"));
    running.shutdown().unwrap();

    let db = attend_study::db::Responses::open(&dir.join("responses.sqlite")).unwrap();
    let r = db.record(&id).unwrap().unwrap();
    assert_eq!(
        r.trials.iter().map(|t| t.count).collect::<Vec<_>>(),
        [Some(5), Some(3)]
    );
    assert_eq!(
        (r.trials[0].scene.as_str(), r.trials[1].scene.as_str()),
        ("a", "b")
    );
    assert_eq!(r.trials[0].exposures, 1);
    assert!(r.participant.completed_at.is_some());
}

/// Nothing tells a participant, or a script using only the API, the condition before
/// it is over: each stage offers only the images it shows, at URLs that name the
/// participant's slot, every other slot is 404, and every image of the study is served
/// at the same byte length (the fixture's files differ in size) and decodes to the
/// file's pixels.
#[test]
fn the_condition_does_not_leak() {
    let tmp = fixture("leak");
    let dir = tmp.path();
    let running = start(dir);
    let c = Client::new(running.addr());
    let fetch = |url: &str| c.get_bytes(url);
    let mut lengths = std::collections::BTreeSet::new();
    let mut decoded_ok = 0;
    let sizes: std::collections::BTreeSet<u64> = std::fs::read_dir(dir.join("images"))
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .collect();
    assert!(
        sizes.len() > 1,
        "the fixture's images should differ in size"
    );
    for _ in 0..4 {
        let id = c.participant();
        let base = format!("/api/participants/{id}/images");
        let slots = [
            "1", "2", "1-left", "1-right", "2-left", "2-right", "0", "3-left",
        ];
        let mut offered = |stage_slots: &[&str]| {
            for slot in slots {
                let (status, body) = fetch(&format!("{base}/{slot}"));
                if stage_slots.contains(&slot) {
                    assert_eq!(status, 200, "{slot}");
                    lengths.insert(body.len());
                    let img = image::load_from_memory(&body).unwrap();
                    assert!(img.width() >= 4);
                    decoded_ok += 1;
                } else {
                    assert_eq!(status, 404, "{slot} offered too early or late");
                }
            }
        };
        offered(&["1"]);
        c.post(&format!("/api/participants/{id}/exposures/1"), json!({}));
        let (_, state) = c.post(&format!("/api/participants/{id}/trials/1"), trial(5));
        assert_eq!(state["images"][0], Value::Null);
        assert_eq!(state["forced"], json!([null, null]));
        offered(&["2"]);
        c.post(&format!("/api/participants/{id}/exposures/2"), json!({}));
        c.post(&format!("/api/participants/{id}/trials/2"), trial(3));
        let (_, state) = c.post(
            &format!("/api/participants/{id}/questionnaire"),
            questionnaire(),
        );
        assert_eq!(state["images"], json!([null, null]));
        assert_eq!(state["forced"][1], Value::Null);
        assert_eq!(state["forced"][0]["left"], json!(format!("{base}/1-left")));
        offered(&["1-left", "1-right"]);
        c.post(
            &format!("/api/participants/{id}/forced/1"),
            json!({ "side": "left" }),
        );
        offered(&["2-left", "2-right"]);
        c.post(
            &format!("/api/participants/{id}/forced/2"),
            json!({ "side": "left" }),
        );
        offered(&[]);
    }
    assert_eq!(lengths.len(), 1, "served lengths {lengths:?}");
    assert_eq!(decoded_ok, 4 * 6);
    // The old fixed positions are gone.
    let (status, _) = fetch("/images/0.png");
    assert_eq!(status, 404);
    running.shutdown().unwrap();
}

/// One address may create at most MAX_JOINS_PER_ADDRESS participants a minute; past
/// that it is told 429 with the reason, while its participants go on.
#[test]
fn creating_participants_is_rate_limited_per_address() {
    let tmp = fixture("rate");
    let dir = tmp.path();
    let running = start(dir);
    let c = Client::new(running.addr());
    let ids: Vec<String> = (0..server::MAX_JOINS_PER_ADDRESS)
        .map(|_| c.participant())
        .collect();
    let (s, v) = c.post("/api/participants", json!({ "consent": true }));
    assert_eq!(s, 429, "{v}");
    assert!(v.to_string().contains("try again later"), "{v}");
    let (s, _) = c.get(&format!("/api/participants/{}", ids[0]));
    assert_eq!(s, 200);
    running.shutdown().unwrap();
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let tmp = fixture("bad");
    let dir = tmp.path();
    let running = start(dir);
    let c = Client::new(running.addr());
    assert_eq!(
        c.post("/api/participants", json!({ "consent": false })).0,
        400
    );
    assert_eq!(
        c.post("/api/participants", json!({ "consent": true, "name": "x" }))
            .0,
        400
    );
    let id = c.participant();
    let p = |rest: &str| format!("/api/participants/{id}/{rest}");
    let cases = [
        (
            p("trials/1"),
            json!({ "display_ms": 500.0, "frames": 30, "decode_ms": 1.0 }),
            "count",
        ),
        (
            p("trials/1"),
            json!({ "count": 5, "display_ms": -1.0, "frames": 30, "decode_ms": 1.0 }),
            "display_ms",
        ),
        (
            p("trials/1"),
            json!({ "count": 99999, "display_ms": 5.0, "frames": 30, "decode_ms": 1.0 }),
            "count",
        ),
        (
            p("trials/1"),
            json!({ "count": "five", "display_ms": 5.0, "frames": 30, "decode_ms": 1.0 }),
            "invalid type",
        ),
        (
            p("trials/1"),
            json!({ "count": 5, "display_ms": 5.0, "frames": 30, "decode_ms": 1.0, "extra": 1 }),
            "extra",
        ),
    ];
    for (path, body, needle) in cases {
        let (s, v) = c.post(&path, body);
        assert_eq!(s, 400, "{path}: {v}");
        assert!(
            v["error"].as_str().unwrap().contains(needle),
            "{v} should name {needle}"
        );
    }
    assert_eq!(c.post(&p("trials/3"), trial(1)).0, 404);
    assert_eq!(c.post(&p("trials/1"), trial(5)).0, 200);
    assert_eq!(c.post(&p("trials/2"), trial(5)).0, 200);
    let mut q = questionnaire();
    q["sex"] = json!("robot");
    let (s, v) = c.post(&p("questionnaire"), q);
    assert_eq!(s, 400);
    assert!(v["error"].as_str().unwrap().contains("sex"));
    let mut q = questionnaire();
    q["quality_first"] = json!(7);
    assert_eq!(c.post(&p("questionnaire"), q).0, 400);
    let mut q = questionnaire();
    q["remarks"] = json!("x".repeat(3000));
    assert_eq!(c.post(&p("questionnaire"), q).0, 400);
    assert_eq!(c.post(&p("questionnaire"), questionnaire()).0, 200);
    assert_eq!(c.post(&p("forced/1"), json!({ "side": "middle" })).0, 400);
    // Unknown participants and malformed ids.
    assert_eq!(
        c.get("/api/participants/0123456789abcdef0123456789abcdef")
            .0,
        404
    );
    assert_eq!(c.get("/api/participants/..%2F..%2Fetc").0, 404);
    assert_eq!(
        c.post(
            "/api/participants/0123456789abcdef0123456789abcdef/trials/1",
            trial(1)
        )
        .0,
        404
    );

    let addr = running.addr();
    // Malformed JSON, a wrong content type and an oversized body.
    let body = b"{\"consent\": tru";
    let req = format!(
        "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let (status, _) = raw(addr, &[req.as_bytes(), body].concat());
    assert!(status.contains(" 400 "), "{status}");
    let req = "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: text/plain\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{}";
    assert!(raw(addr, req.as_bytes()).0.contains(" 415 "));
    let big = vec![b' '; MAX_BODY_BYTES + 10];
    let req = format!(
        "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        big.len()
    );
    assert!(
        raw(addr, &[req.as_bytes(), &big].concat())
            .0
            .contains(" 413 ")
    );
    // The exact media type, and objects only.
    for (content_type, body, wanted) in [
        ("application/jsonfoo", "{}", " 415 "),
        ("application/json", "[true]", " 400 "),
        // No repeated keys (the last would win), no unknown fields at any depth.
        (
            "application/json",
            r#"{"consent":false,"consent":true}"#,
            " 400 ",
        ),
        (
            "application/json",
            r#"{"consent":true,"screen":{"width":1,"height":1,"pixel_ratio":1,"x":1}}"#,
            " 400 ",
        ),
    ] {
        let req = format!(
            "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        let (status, _) = raw(addr, req.as_bytes());
        assert!(status.contains(wanted), "{content_type} {body}: {status}");
    }
    // Methods: a 405 says which ones the path takes.
    for (req, allow) in [
        ("DELETE /api/study", "GET, HEAD"),
        ("PUT /api/participants", "POST"),
        ("POST /style.css", "GET, HEAD"),
    ] {
        let req = format!("{req} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
        let mut s = TcpStream::connect(addr).unwrap();
        s.write_all(req.as_bytes()).unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        assert!(out.starts_with("HTTP/1.1 405 "), "{out}");
        assert!(
            out.lines()
                .any(|l| l.eq_ignore_ascii_case(&format!("allow: {allow}"))),
            "{req}: {out}"
        );
        assert!(out.contains("frame-ancestors 'none'") && out.contains("base-uri 'none'"));
        // No banner naming the HTTP library.
        assert!(
            out.lines()
                .any(|l| l.eq_ignore_ascii_case("server: attend"))
                && !out.to_ascii_lowercase().contains("tiny-http"),
            "{out}"
        );
    }
    running.shutdown().unwrap();
}

#[test]
fn no_file_outside_the_served_set_can_be_read() {
    let tmp = fixture("traversal");
    let dir = tmp.path();
    let running = start(dir);
    let addr = running.addr();
    let attempts = [
        "/images/../secret.txt",
        "/images/..%2Fsecret.txt",
        "/images/%2e%2e/secret.txt",
        "/images/..%5csecret.txt",
        "/images/a_HQ.png",
        "/images/0.png/../../secret.txt",
        "/images/-1.png",
        "/images/999.png",
        "/images/0000001.png",
        "/../secret.txt",
        "/secret.txt",
        "/manifest.json",
        "/responses.sqlite",
        "/images/",
        "//etc/passwd",
        "/app.js/../../secret.txt",
        "/%2e%2e/%2e%2e/etc/passwd",
    ];
    for path in attempts {
        let req = format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
        let (status, body) = raw(addr, req.as_bytes());
        assert!(status.contains(" 404 "), "{path}: {status}");
        let body = String::from_utf8_lossy(&body);
        assert!(
            !body.contains("do not serve") && !body.contains("root:"),
            "{path}: {body}"
        );
    }
    // What is served: the pages (images only to their participant, at their stage).
    for path in ["/", "/app.js", "/style.css"] {
        let req = format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
        assert!(raw(addr, req.as_bytes()).0.contains(" 200 "), "{path}");
    }
    running.shutdown().unwrap();
}

#[test]
fn a_participant_resumes_after_a_server_restart() {
    let tmp = fixture("resume");
    let dir = tmp.path();
    let running = start(dir);
    let c = Client::new(running.addr());
    let id = c.participant();
    c.post(&format!("/api/participants/{id}/exposures/1"), json!({}));
    assert_eq!(
        c.post(&format!("/api/participants/{id}/trials/1"), trial(4))
            .0,
        200
    );
    // Image 2 went up, then the tab was closed and the server stopped.
    c.post(&format!("/api/participants/{id}/exposures/2"), json!({}));
    running.shutdown().unwrap();

    let running = start(dir);
    let c = Client::new(running.addr());
    let (s, state) = c.get(&format!("/api/participants/{id}"));
    assert_eq!(s, 200);
    assert_eq!(
        (state["stage"].as_str(), state["position"].as_u64()),
        (Some("trial"), Some(2))
    );
    // The page learns that image 2 has been shown once already; showing it again counts.
    assert_eq!(state["exposures"], json!([1, 1]));
    assert_eq!(
        c.post(&format!("/api/participants/{id}/exposures/2"), json!({}))
            .1["exposures"],
        json!(2)
    );
    assert_eq!(
        c.post(&format!("/api/participants/{id}/trials/2"), trial(5))
            .0,
        200
    );
    running.shutdown().unwrap();
    let db = attend_study::db::Responses::open(&dir.join("responses.sqlite")).unwrap();
    let r = db.record(&id).unwrap().unwrap();
    assert_eq!(r.trials.len(), 2);
    assert_eq!(r.trials[0].count, Some(4));
    assert_eq!(r.trials[1].exposures, 2);
}

#[test]
fn conditions_are_balanced_across_participants() {
    let tmp = fixture("balance");
    let dir = tmp.path();
    let running = start(dir);
    let c = Client::new(running.addr());
    for _ in 0..12 {
        c.participant();
    }
    running.shutdown().unwrap();
    let db = attend_study::db::Responses::open(&dir.join("responses.sqlite")).unwrap();
    let mut counts = std::collections::BTreeMap::new();
    for r in db.records().unwrap() {
        *counts.entry(r.participant.condition).or_insert(0) += 1;
    }
    // Weights 2:1:1:1:1 over 12 participants: 4, 2, 2, 2, 2.
    assert_eq!(counts["HQ/HQ"], 4, "{counts:?}");
    for c in ["HQ/LQ", "LQ/HQ", "HQ/SQ", "SQ/HQ"] {
        assert_eq!(counts[c], 2, "{counts:?}");
    }
}

/// A raw connection whose reads give up after `secs` (so a test cannot hang).
fn connect(addr: SocketAddr, secs: u64) -> TcpStream {
    let s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_secs(secs)))
        .unwrap();
    s
}

/// Reads until the server closes the connection (or the read times out) and returns
/// what came.
fn read_all(s: &mut TcpStream) -> String {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => out.extend_from_slice(&buf[..n]),
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// A participant created and taken through their first trial over fresh connections,
/// each read bounded by a timeout: the proof that the server still serves others.
fn second_participant_is_served(addr: SocketAddr) {
    let body = r#"{"consent":true}"#;
    let mut s = connect(addr, 5);
    write!(
        s,
        "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let reply = read_all(&mut s);
    assert!(reply.starts_with("HTTP/1.1 201 "), "{reply}");
    let id = reply
        .split("\"id\":\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap()
        .to_string();
    let mut s = connect(addr, 5);
    write!(
        s,
        "GET /api/participants/{id}/images/1 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let reply = read_all(&mut s);
    assert!(
        reply.starts_with("HTTP/1.1 200 "),
        "{}",
        &reply[..80.min(reply.len())]
    );
}

/// Issue 19.1: a declared body length is never allocated, on any route; a length past
/// u64 is a clean 400; many of them in a row leave every worker alive.
#[test]
fn huge_declared_lengths_neither_allocate_nor_kill() {
    let tmp = fixture("lengths");
    let dir = tmp.path();
    let running = start(dir);
    let addr = running.addr();
    for _ in 0..3 * server::WORKERS {
        for (request, wanted) in [
            (
                "GET /style.css HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000000000\r\n\r\n",
                "HTTP/1.1 200 ",
            ),
            (
                "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000000000000\r\n\r\n{",
                "HTTP/1.1 413 ",
            ),
            (
                "GET / HTTP/1.1\r\nHost: x\r\nContent-Length: 18446744073709551615\r\n\r\n",
                "HTTP/1.1 ",
            ),
            (
                "GET / HTTP/1.1\r\nHost: x\r\nContent-Length: 99999999999999999999999\r\n\r\n",
                "HTTP/1.1 400 ",
            ),
        ] {
            let mut s = connect(addr, 5);
            s.write_all(request.as_bytes()).unwrap();
            let reply = read_all(&mut s);
            assert!(reply.starts_with(wanted), "{request:?}: {reply:?}");
        }
    }
    second_participant_is_served(addr);
    running.shutdown().unwrap();
}

/// Issue 19.2: stalled connections of every kind — a body that stops, a chunked body
/// that stops, `Expect: 100-continue` with a length past the limit, ten pipelined GETs
/// never read, a head that never ends — do not hold up anyone else, and each is closed
/// (or answered 408) within its timeout.
#[test]
fn stalled_connections_do_not_freeze_others() {
    let tmp = fixture("stalled");
    let dir = tmp.path();
    let running = start(dir);
    let addr = running.addr();
    let wait = server::BODY_TIMEOUT_S.max(server::HEADER_TIMEOUT_S) + 5;
    let json = "Content-Type: application/json";
    let stalls = [
        format!(
            "POST /api/participants HTTP/1.1\r\nHost: x\r\n{json}\r\nContent-Length: 16000\r\n\r\n{{"
        ),
        format!(
            "POST /api/participants HTTP/1.1\r\nHost: x\r\n{json}\r\nTransfer-Encoding: chunked\r\n\r\n5\r\n{{\"con"
        ),
        format!(
            "POST /api/participants HTTP/1.1\r\nHost: x\r\n{json}\r\nExpect: 100-continue\r\nContent-Length: 10000000\r\n\r\n"
        ),
        "GET /api/study HTTP/1.1\r\nHost: x\r\n\r\n".repeat(10),
        "GET /api/study HTTP/1.1\r\nHost: x\r\nX-Slow: ".to_string(),
    ];
    // More stalled connections of each kind than the server has workers.
    let mut held = Vec::new();
    for request in &stalls {
        for _ in 0..2 * server::WORKERS {
            let mut s = connect(addr, wait);
            s.write_all(request.as_bytes()).unwrap();
            held.push((request.clone(), s));
        }
    }
    let start = std::time::Instant::now();
    second_participant_is_served(addr);
    // Each stalled connection ends within its timeout: the stopped bodies with 408, the
    // oversized Expect with 413 (and no 100 Continue), the never-read pipeline with the
    // answers it asked for, the endless head by the connection closing.
    for (request, mut s) in held {
        let reply = read_all(&mut s);
        let wanted = if request.starts_with("GET /api/study HTTP/1.1\r\nHost: x\r\n\r\n") {
            "HTTP/1.1 200 "
        } else if request.contains("Expect") {
            "HTTP/1.1 413 "
        } else if request.contains("X-Slow") {
            ""
        } else {
            "HTTP/1.1 408 "
        };
        assert!(reply.starts_with(wanted), "{request:?}: {reply:?}");
        assert!(!reply.contains("100 Continue"), "{request:?}: {reply:?}");
    }
    assert!(start.elapsed().as_secs() < wait, "{:?}", start.elapsed());
    second_participant_is_served(addr);
    running.shutdown().unwrap();
}

/// Issue 19.4: a head past the size or field limit is refused with 431; connections
/// from one address past their cap are closed on arrival, and served again once others
/// close; many idle connections add no threads.
#[test]
fn header_and_connection_limits_hold() {
    let tmp = fixture("limits");
    let dir = tmp.path();
    let running = start(dir);
    let addr = running.addr();
    let long = format!(
        "GET / HTTP/1.1\r\nHost: x\r\nX-Long: {}\r\n\r\n",
        "a".repeat(server::MAX_HEADER_BYTES + 1)
    );
    let many = format!(
        "GET / HTTP/1.1\r\nHost: x\r\n{}\r\n",
        (0..=server::MAX_HEADERS)
            .map(|i| format!("X-{i}: 1\r\n"))
            .collect::<String>()
    );
    for request in [long, many] {
        let mut s = connect(addr, 5);
        let _ = s.write_all(request.as_bytes());
        let reply = read_all(&mut s);
        assert!(reply.starts_with("HTTP/1.1 431 "), "{reply:?}");
    }
    // This server's threads (named by its port; Linux lists them in /proc, elsewhere
    // the count is 0 and the check is skipped).
    let name = format!("study-{}", addr.port());
    let threads = || {
        std::fs::read_dir("/proc/self/task")
            .map(|d| {
                d.filter_map(|t| t.ok())
                    .filter(|t| {
                        std::fs::read_to_string(t.path().join("comm"))
                            .is_ok_and(|c| c.trim() == name)
                    })
                    .count()
            })
            .unwrap_or(0)
    };
    // Connections held open after one answered request each (keep-alive), so that the
    // server has certainly accepted every one of them before the next arrives.
    let idle: Vec<TcpStream> = (0..server::MAX_CONNECTIONS_PER_ADDRESS)
        .map(|_| {
            let mut s = connect(addr, 5);
            s.write_all(b"GET /style.css HTTP/1.1\r\nHost: x\r\n\r\n")
                .unwrap();
            let mut head = [0u8; 12];
            s.read_exact(&mut head).unwrap();
            assert_eq!(&head, b"HTTP/1.1 200");
            s
        })
        .collect();
    // Past the cap the connection is closed at once, unanswered.
    let mut over = connect(addr, 5);
    let _ = over.write_all(b"GET /api/study HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    let reply = read_all(&mut over);
    assert_eq!(reply, "", "a connection past the cap was answered");
    // Open connections cost no threads: the server's stay within its pools (Linux;
    // elsewhere the count is 0).
    let held = threads();
    assert!(
        held <= server::WORKERS + server::BLOCKING_THREADS,
        "{held} threads for {} connections",
        idle.len()
    );
    drop(idle);
    std::thread::sleep(std::time::Duration::from_millis(200));
    second_participant_is_served(addr);
    running.shutdown().unwrap();
}

/// Issue 19.5: a user agent that is not UTF-8 is stored lossily, not a dropped
/// connection; `Expect: 100-continue` within the limit gets its 100 and then its answer.
#[test]
fn odd_but_valid_requests_are_answered() {
    let tmp = fixture("odd");
    let dir = tmp.path();
    let running = start(dir);
    let addr = running.addr();
    let body = r#"{"consent":true}"#;
    let mut s = connect(addr, 5);
    s.write_all(
        &[
            b"POST /api/participants HTTP/1.1\r\nHost: x\r\nUser-Agent: caf\xe9 \xff\r\n".as_slice(),
            format!(
                "Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            )
            .as_bytes(),
        ]
        .concat(),
    )
    .unwrap();
    let reply = read_all(&mut s);
    assert!(reply.starts_with("HTTP/1.1 201 "), "{reply}");
    let mut s = connect(addr, 5);
    write!(
        s,
        "POST /api/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nExpect: 100-continue\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    )
    .unwrap();
    let mut buf = [0u8; 256];
    let n = s.read(&mut buf).unwrap();
    let first = String::from_utf8_lossy(&buf[..n]).to_string();
    assert!(first.starts_with("HTTP/1.1 100 Continue"), "{first}");
    s.write_all(body.as_bytes()).unwrap();
    let reply = first + &read_all(&mut s);
    assert!(reply.contains("HTTP/1.1 201 "), "{reply}");
    running.shutdown().unwrap();
}
