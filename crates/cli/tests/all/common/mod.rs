//! What the command-line tests share: running the binary, a temporary folder per test,
//! and a minimal WebDriver client for headless Chromium.
//!
//! Chromium and chromedriver come from Debian's `chromium` and `chromium-driver`
//! (`.ci/run` installs them). Without them a browser test prints why and skips, unless
//! `ATTEND_REQUIRE_BROWSER=1` (set by CI), where it fails.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// Runs the `attend` binary with `args` and extra environment `env`: whether it
/// succeeded, its stdout and its stderr.
pub fn attend_env(args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_attend"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("the binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh folder for one test, removed when the test ends (passed or failed).
pub struct Temp(pub PathBuf);

impl std::ops::Deref for Temp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Temp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// An empty folder `attend-PREFIX-TAG-PID` in the system's temporary folder.
pub fn temp_in(prefix: &str, tag: &str) -> Temp {
    let d = std::env::temp_dir().join(format!("attend-{prefix}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Temp(d)
}

/// A minimal W3C WebDriver client for chromedriver.
pub struct Driver {
    base: String,
    session: String,
    process: Child,
}

const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

impl Driver {
    pub fn start(chromium: &str, chromedriver: &str, profile: &Path) -> Driver {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let process = Command::new(chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let base = format!("http://127.0.0.1:{port}");
        let start = Instant::now();
        while ureq::get(&format!("{base}/status")).call().is_err() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "chromedriver did not start"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        // The flags this workplace's machines need (closed network; running as root).
        let args = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1024,768",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([format!("--user-data-dir={}", profile.display())])
        .collect::<Vec<_>>();
        let caps = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": { "binary": chromium, "args": args }
        }}});
        let mut d = Driver {
            base,
            session: String::new(),
            process,
        };
        let v = d.post("/session", caps);
        d.session = v["sessionId"].as_str().expect("a session id").to_string();
        d
    }

    pub fn post(&self, path: &str, body: Value) -> Value {
        let url = if path == "/session" {
            format!("{}{path}", self.base)
        } else {
            format!("{}/session/{}{path}", self.base, self.session)
        };
        let mut r = ureq::post(&url)
            .config()
            .http_status_as_error(false)
            .build()
            .send_json(&body)
            .unwrap_or_else(|e| panic!("WebDriver {path}: {e}"));
        let v: Value = r.body_mut().read_json().unwrap();
        assert!(r.status().is_success(), "WebDriver {path}: {v}");
        v["value"].clone()
    }

    pub fn goto(&self, url: &str) {
        self.post("/url", json!({ "url": url }));
    }

    pub fn find(&self, css: &str) -> String {
        let v = self.post("/element", json!({ "using": "css selector", "value": css }));
        v[ELEMENT].as_str().unwrap().to_string()
    }

    pub fn click(&self, css: &str) {
        let e = self.find(css);
        self.post(&format!("/element/{e}/click"), json!({}));
    }

    pub fn type_into(&self, css: &str, text: &str) {
        let e = self.find(css);
        self.post(&format!("/element/{e}/value"), json!({ "text": text }));
    }

    pub fn script(&self, js: &str) -> Value {
        self.post("/execute/sync", json!({ "script": js, "args": [] }))
    }

    /// Polls `js` (an expression) until it is true.
    pub fn wait(&self, js: &str, what: &str) {
        let start = Instant::now();
        loop {
            if self.script(&format!("return !!({js});")) == json!(true) {
                return;
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "timed out waiting for {what}"
            );
            std::thread::sleep(Duration::from_millis(40));
        }
    }

    pub fn wait_page(&self, id: &str) {
        self.wait(
            &format!("document.getElementById('{id}') && !document.getElementById('{id}').hidden"),
            id,
        );
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = ureq::delete(&format!("{}/session/{}", self.base, self.session)).call();
        }
        let _ = self.process.kill();
        let _ = self.process.wait();
    }
}

pub fn browser() -> Option<(String, String)> {
    let chromium = std::env::var("ATTEND_CHROMIUM").unwrap_or("/usr/bin/chromium".into());
    let driver = std::env::var("ATTEND_CHROMEDRIVER").unwrap_or("/usr/bin/chromedriver".into());
    if Path::new(&chromium).is_file() && Path::new(&driver).is_file() {
        return Some((chromium, driver));
    }
    let why =
        format!("{chromium} or {driver} missing (install Debian's chromium and chromium-driver)");
    if std::env::var_os("ATTEND_REQUIRE_BROWSER").is_some() {
        panic!("ATTEND_REQUIRE_BROWSER is set but {why}");
    }
    eprintln!("skipping the browser test: {why}");
    None
}
