//! Rendering cut into chunks at key frames gives the frames one machine gives, byte for
//! byte: chunks run by hand, and a real Slurm job array (when Slurm is installed and the
//! test runs as root, which the local controller and node daemons need).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use crate::common::{Temp, attend_env as attend};

fn ok(args: &[&str], env: &[(&str, &str)]) -> String {
    let (ok, out, err) = attend(args, env);
    assert!(ok, "attend {args:?}: {err}");
    out
}

fn temp(tag: &str) -> Temp {
    crate::common::temp_in("cluster", tag)
}

/// A small moving shot on the built-in office: a camera move (so IBR reuses pixels),
/// carried-over budget and until-invisible (so frames depend on the frames before them
/// unless a key frame cuts the chain).
fn shot(dir: &Path, name: &str, keyframe_every: Option<u32>) -> PathBuf {
    let path = dir.join(name);
    let keyframes = keyframe_every
        .map(|n| format!("keyframe_every = {n}\n"))
        .unwrap_or_default();
    std::fs::write(
        &path,
        format!(
            r#"scene = "builtin:office"
resolution = [48, 36]

[frames]
fps = 24
count = 16

[camera]
keys = [
  {{ time = 0.0, eye = [-1.3, 1.45, 2.6], target = [-0.6, 0.85, -1.6], yfov = 60 }},
  {{ time = 1.0, eye = [-0.2, 1.5, 2.5], target = [0.2, 0.85, -1.7] }},
]

[task.importance]
"teapot*" = 3

[budget]
samples_per_frame = 8000
carry_over = true
until_invisible = true
{keyframes}"#
        ),
    )
    .unwrap();
    path
}

fn frames_equal(a: &Path, b: &Path, frames: std::ops::Range<u32>) -> Vec<u32> {
    frames
        .filter(|f| {
            let name = format!("frame_{f:04}.exr");
            std::fs::read(a.join(&name)).unwrap() != std::fs::read(b.join(&name)).unwrap()
        })
        .collect()
}

/// What a frame's record says, without its timings.
fn records(path: &Path) -> Vec<(u64, u64, u64, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (
                v["frame"].as_u64().unwrap(),
                v["samples"].as_u64().unwrap(),
                v["rays"].as_u64().unwrap(),
                v["reused_share"].to_string(),
            )
        })
        .collect()
}

/// Chunks rendered by hand (the later one first) into one folder give the frames and,
/// once collected, the statistics of one uninterrupted run; without key frames frame 4
/// differs (IBR and carried budget chain it to frame 3), so the comparison can fail.
#[test]
fn chunks_cut_at_key_frames_render_what_one_run_renders() {
    let d = temp("chunks");
    let keyed = shot(&d.0, "keyed.toml", Some(4));
    let plain = shot(&d.0, "plain.toml", None);
    let (one, parts, chained) = (d.0.join("one"), d.0.join("parts"), d.0.join("chained"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    ok(
        &["render", &s(&keyed), "--frames", "0..8", "--out", &s(&one)],
        &[],
    );
    ok(
        &[
            "render",
            &s(&plain),
            "--frames",
            "0..8",
            "--out",
            &s(&chained),
        ],
        &[],
    );
    let plan = ok(
        &[
            "cluster",
            "slurm",
            &s(&keyed),
            "--frames",
            "0..8",
            "--out",
            &s(&parts),
        ],
        &[],
    );
    assert!(plan.contains("2 tasks of up to 4 frames"), "{plan}");
    let script = std::fs::read_to_string(parts.join("cluster/render.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-1") && script.contains("--chunk"),
        "{script}"
    );
    for frames in ["4..8", "0..4"] {
        ok(
            &[
                "render",
                &s(&keyed),
                "--frames",
                frames,
                "--out",
                &s(&parts),
                "--chunk",
            ],
            &[],
        );
    }
    assert_eq!(frames_equal(&one, &parts, 0..8), Vec::<u32>::new());
    assert!(parts.join("chunks/0004-0008/checkpoint.bin").is_file());
    // Frames 0..3 are the same in both shots; from the key frame on they part.
    assert_eq!(frames_equal(&one, &chained, 0..8), vec![4, 5, 6, 7]);

    let status = ok(&["cluster", "status", &s(&parts)], &[]);
    assert!(status.contains("8 of 8 frames written"), "{status}");
    let collected = ok(&["cluster", "collect", &s(&parts)], &[]);
    assert!(collected.contains("all 8 frames"), "{collected}");
    assert_eq!(
        records(&parts.join("stats.jsonl")),
        records(&one.join("stats.jsonl"))
    );

    // A missing frame: status offers to resubmit its chunk, collect names it.
    std::fs::remove_file(parts.join("frame_0006.exr")).unwrap();
    let status = ok(&["cluster", "status", &s(&parts)], &[]);
    assert!(status.contains("sbatch --array=1 "), "{status}");
    let (done, _, err) = attend(&["cluster", "collect", &s(&parts)], &[]);
    assert!(!done && err.contains("1 frames missing (6)"), "{err}");
}

/// Frame 0 of the small shot at 100 samples a pixel with the invisible-error stop: the
/// round that meets the budget's last sample once took none (a further sample's key,
/// rising with the count, set the cut above every sample it could take) and repeated
/// forever; the frame now spends its budget and says so.
#[test]
fn a_budget_ending_near_the_threshold_is_spent() {
    let d = temp("threshold");
    let keyed = shot(&d.0, "keyed.toml", Some(4));
    let out = d.0.join("out");
    let summary = ok(
        &[
            "render",
            keyed.to_str().unwrap(),
            "--frames",
            "0..1",
            "--spp",
            "100",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert!(
        summary.contains("frames stopped: 1 on samples"),
        "{summary}"
    );
}

/// What a cluster render refuses, naming what to change.
#[test]
fn cluster_refusals() {
    let d = temp("refusals");
    let keyed = shot(&d.0, "keyed.toml", Some(4));
    let plain = shot(&d.0, "plain.toml", None);
    let out = d.0.join("out");
    let (s_keyed, s_plain, s_out) = (
        keyed.to_str().unwrap(),
        plain.to_str().unwrap(),
        out.to_str().unwrap(),
    );
    for (args, needle) in [
        (
            vec!["cluster", "slurm", s_plain, "--out", s_out],
            "set `keyframe_every = N`",
        ),
        (
            vec!["cluster", "slurm", s_keyed, "--out", s_out, "--chunk", "6"],
            "--chunk 6: expected a multiple of the shot's keyframe_every (4)",
        ),
        (
            vec![
                "cluster", "slurm", s_keyed, "--out", s_out, "--frames", "2..8",
            ],
            "the first frame must be a key frame",
        ),
        (
            vec![
                "cluster", "slurm", s_keyed, "--out", s_out, "--", "--frames", "0..2",
            ],
            "the plan sets each chunk's --frames",
        ),
        (
            vec![
                "cluster", "slurm", s_keyed, "--out", s_out, "--", "--spp", "x",
            ],
            "the render options after --: invalid value 'x'",
        ),
        (
            vec![
                "cluster",
                "slurm",
                s_keyed,
                "--out",
                s_out,
                "--mem",
                "8G\n#SBATCH --x",
            ],
            "--mem",
        ),
        (
            vec![
                "render", s_keyed, "--frames", "2..8", "--out", s_out, "--chunk",
            ],
            "a chunk must start at a key frame",
        ),
        (vec!["cluster", "status", s_out], "cluster/plan.json"),
    ] {
        let (done, _, err) = attend(&args, &[]);
        assert!(!done && err.contains(needle), "{args:?}: {err}");
    }
    assert!(!out.join("cluster/render.sbatch").exists());
}

/// A local Slurm: munged, slurmctld and slurmd on this machine with their state in a
/// temporary folder; stopped when dropped.
struct Slurm {
    dir: PathBuf,
    conf: PathBuf,
}

impl Slurm {
    /// Starts it, or says why it cannot.
    fn start(dir: &Path) -> Result<Slurm, String> {
        for program in [
            "slurmctld",
            "slurmd",
            "munged",
            "sbatch",
            "squeue",
            "scancel",
        ] {
            if which(program).is_none() {
                return Err(format!(
                    "{program} is not installed (Debian: slurm-wlm, munge)"
                ));
            }
        }
        let uid = Command::new("id")
            .arg("-u")
            .output()
            .map_err(|e| e.to_string())?;
        if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
            return Err("the local Slurm daemons need root".into());
        }
        if !Path::new("/etc/munge/munge.key").is_file() {
            return Err("/etc/munge/munge.key is missing".into());
        }
        if !munge_answers() {
            std::fs::create_dir_all("/run/munge").map_err(|e| e.to_string())?;
            run("chown", &["munge:munge", "/run/munge"])?;
            run("runuser", &["-u", "munge", "--", "/usr/sbin/munged"])?;
            let start = Instant::now();
            while !munge_answers() {
                if start.elapsed() > Duration::from_secs(10) {
                    return Err("munged did not start".into());
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        let host = String::from_utf8_lossy(
            &Command::new("hostname")
                .arg("-s")
                .output()
                .map_err(|e| e.to_string())?
                .stdout,
        )
        .trim()
        .to_string();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let port = || {
            std::net::TcpListener::bind("127.0.0.1:0")
                .unwrap()
                .local_addr()
                .unwrap()
                .port()
        };
        let d = dir.display();
        for sub in ["state", "spool"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=attendtest\nSlurmctldHost={host}\nSlurmUser=root\nSlurmdUser=root\n\
                 AuthType=auth/munge\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
                 SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldPort={}\nSlurmdPort={}\nProctrackType=proctrack/linuxproc\n\
                 TaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\nSchedulerType=sched/builtin\n\
                 SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\nReturnToService=2\n\
                 SlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\nMpiDefault=none\n\
                 NodeName={host} CPUs={cpus} RealMemory=1000 State=UNKNOWN\n\
                 PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                port(),
                port()
            ),
        )
        .unwrap();
        let slurm = Slurm {
            dir: dir.to_path_buf(),
            conf: conf.clone(),
        };
        let c = conf.to_str().unwrap();
        run("slurmctld", &["-f", c])?;
        run("slurmd", &["-f", c])?;
        let start = Instant::now();
        loop {
            let o = Command::new("sinfo")
                .args(["-h", "-o", "%t"])
                .env("SLURM_CONF", &conf)
                .output();
            if o.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle") {
                return Ok(slurm);
            }
            if start.elapsed() > Duration::from_secs(30) {
                return Err(format!(
                    "the local Slurm node did not come up (logs in {})",
                    dir.display()
                ));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn env(&self) -> [(&str, &str); 1] {
        [("SLURM_CONF", self.conf.to_str().unwrap())]
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        for daemon in ["slurmd", "slurmctld"] {
            if let Ok(pid) = std::fs::read_to_string(self.dir.join(format!("{daemon}.pid"))) {
                let _ = Command::new("kill").arg(pid.trim()).status();
            }
        }
    }
}

fn which(program: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .chain(["/usr/sbin", "/sbin"])
        .map(|d| Path::new(d).join(program))
        .find(|p| p.is_file())
}

fn run(program: &str, args: &[&str]) -> Result<(), String> {
    let path = which(program).ok_or_else(|| format!("{program} not found"))?;
    let o = Command::new(path)
        .args(args)
        .output()
        .map_err(|e| format!("{program}: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{program} {args:?}: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

fn munge_answers() -> bool {
    Command::new("sh")
        .args(["-c", "munge -n | unmunge"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Polls `attend cluster status` until every frame is written.
fn wait_done(out: &str, env: &[(&str, &str)], limit: Duration) -> String {
    let start = Instant::now();
    loop {
        let status = ok(&["cluster", "status", out], env);
        if status.contains("every frame is written") {
            return status;
        }
        assert!(
            start.elapsed() < limit,
            "not done after {limit:?}:\n{status}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// The demo-sized shot's 16 frames, a key frame every 4, as a 4-task Slurm array: every
/// frame equals the single-machine render. Then a task cancelled mid-chunk and
/// resubmitted by `status --resubmit` resumes after its last finished frame and the
/// frames are still identical.
#[test]
fn slurm_array_renders_what_one_machine_renders() {
    let d = temp("slurm");
    let slurm = match Slurm::start(&d.0.join("slurm")) {
        Ok(s) => s,
        Err(why) => {
            assert!(
                std::env::var_os("ATTEND_REQUIRE_SLURM").is_none(),
                "ATTEND_REQUIRE_SLURM is set, but: {why}"
            );
            eprintln!("skipping the Slurm test: {why}");
            return;
        }
    };
    let env = slurm.env();
    let keyed = shot(&d.0, "keyed.toml", Some(4));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (one, array) = (d.0.join("one"), d.0.join("array"));
    ok(&["render", &s(&keyed), "--out", &s(&one)], &[]);
    let submitted = ok(
        &[
            "cluster",
            "slurm",
            &s(&keyed),
            "--out",
            &s(&array),
            "--cpus-per-task",
            "1",
            "--submit",
        ],
        &env,
    );
    assert!(submitted.contains("submitted job"), "{submitted}");
    wait_done(&s(&array), &env, Duration::from_secs(180));
    ok(&["cluster", "collect", &s(&array)], &env);
    assert_eq!(frames_equal(&one, &array, 0..16), Vec::<u32>::new());
    assert_eq!(
        records(&array.join("stats.jsonl")),
        records(&one.join("stats.jsonl"))
    );

    // Larger frames, so that a task can be cancelled between two of them.
    let (one, cut) = (d.0.join("one-large"), d.0.join("cut"));
    let large = ["--spp", "100"];
    ok(
        &[
            &["render", &s(&keyed), "--frames", "0..8", "--out", &s(&one)][..],
            &large,
        ]
        .concat(),
        &[],
    );
    ok(
        &[
            &[
                "cluster",
                "slurm",
                &s(&keyed),
                "--frames",
                "0..8",
                "--out",
                &s(&cut),
                "--cpus-per-task",
                "1",
                "--submit",
                "--",
            ][..],
            &large,
        ]
        .concat(),
        &env,
    );
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("cluster/plan.json")).unwrap())
            .unwrap();
    let job = plan["job_ids"][0].as_str().unwrap().to_string();
    let first = cut.join("chunks/0000-0004/stats.jsonl");
    let start = Instant::now();
    while std::fs::read_to_string(&first).map_or(0, |t| t.lines().count()) < 1 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "chunk 0 never wrote a frame"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let cancelled = Command::new("scancel")
        .arg(format!("{job}_0"))
        .envs(env)
        .status()
        .unwrap();
    assert!(cancelled.success());
    // Once Slurm has ended the task, status names it and offers it again.
    let start = Instant::now();
    let status = loop {
        let status = ok(&["cluster", "status", &s(&cut)], &env);
        if status.contains("--array=0 ") || status.contains("every frame is written") {
            break status;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "{status}");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(
        !status.contains("every frame is written"),
        "chunk 0 finished before it was cancelled:\n{status}"
    );
    assert!(status.contains("failed (CANCELLED"), "{status}");
    ok(&["cluster", "status", &s(&cut), "--resubmit"], &env);
    wait_done(&s(&cut), &env, Duration::from_secs(180));
    assert_eq!(frames_equal(&one, &cut, 0..8), Vec::<u32>::new());
    let log = std::fs::read_to_string(cut.join("cluster/logs/chunk_0.log")).unwrap();
    assert!(log.contains("CANCELLED"), "{log}");
    assert!(
        log.lines()
            .any(|l| l.starts_with("rendered frames ") && !l.starts_with("rendered frames 0..")),
        "the resubmitted task started again from frame 0:\n{log}"
    );
}
