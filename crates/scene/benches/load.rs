//! Scene loading speed: the 331k-triangle conference room (OBJ) and the demo office.
//! Run with `cargo bench -p attend-scene --bench load`.

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};

fn conference_obj() -> Option<PathBuf> {
    let zip_path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/scenes/obj/conference/conference.zip");
    let file = std::fs::File::open(&zip_path).ok()?;
    let mut archive = zip::ZipArchive::new(file).ok()?;
    let dir = std::env::temp_dir().join("attend-bench-conference");
    archive.extract(&dir).ok()?;
    Some(dir.join("conference.obj"))
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("load");
    g.sample_size(10);
    match conference_obj() {
        Some(path) => {
            g.bench_function("conference_obj_331k", |b| {
                b.iter(|| attend_scene::load_scene(&path).expect("conference loads"))
            });
        }
        None => {
            eprintln!("skipping conference_obj_331k: ../shared/scenes/obj/conference is absent")
        }
    }
    g.bench_function("builtin_office", |b| b.iter(attend_scene::demo::office));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
