//! Scenes shipped as `.zip` archives (as the shared conference room is): the archive is
//! unpacked once into a cache folder named by its path, size and modification time, and
//! the one scene file inside it is loaded from there (its textures and `.mtl` beside it).

use std::path::{Path, PathBuf};

use crate::SceneError;

/// Extensions of the scene files an archive may hold.
const SCENE_EXTENSIONS: [&str; 3] = ["obj", "gltf", "glb"];

/// Unpacks `path` (if not already unpacked) and returns the scene file inside it.
pub(crate) fn extract(path: &Path) -> Result<PathBuf, SceneError> {
    let bad = |message: String| SceneError::Archive {
        path: path.to_path_buf(),
        message,
    };
    let io = |e: std::io::Error| SceneError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    let file = std::fs::File::open(path).map_err(io)?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| bad(format!("not a readable zip: {e}")))?;
    let scenes: Vec<PathBuf> = (0..zip.len())
        .filter_map(|i| zip.by_index(i).ok()?.enclosed_name())
        .filter(|n| {
            n.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| SCENE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    let inner = match scenes.as_slice() {
        [one] => one.clone(),
        [] => return Err(bad("holds no .obj, .gltf or .glb file".into())),
        many => {
            let names: Vec<String> = many.iter().map(|p| p.display().to_string()).collect();
            return Err(bad(format!(
                "holds several scene files ({}); unpack it and name one",
                names.join(", ")
            )));
        }
    };
    // One cache folder per archive version; a finished unpack is marked by a file, so an
    // interrupted one is redone.
    let stamp = {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        std::fs::canonicalize(path)
            .unwrap_or(path.to_path_buf())
            .hash(&mut h);
        meta.len().hash(&mut h);
        meta.modified().ok().hash(&mut h);
        h.finish()
    };
    let dir = std::env::temp_dir().join(format!("attend-archive-{stamp:016x}"));
    let done = dir.join(".complete");
    if !done.is_file() {
        let tmp = std::env::temp_dir().join(format!(
            "attend-archive-{stamp:016x}.tmp{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&tmp);
        zip.extract(&tmp)
            .map_err(|e| bad(format!("cannot unpack: {e}")))?;
        std::fs::write(tmp.join(".complete"), b"").map_err(io)?;
        // Another process may have finished first; either copy is complete.
        if std::fs::rename(&tmp, &dir).is_err() {
            let _ = std::fs::remove_dir_all(&tmp);
            if !done.is_file() {
                return Err(bad(format!("cannot unpack into {}", dir.display())));
            }
        }
    }
    Ok(dir.join(inner))
}
