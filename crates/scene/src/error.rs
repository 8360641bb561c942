//! The crate's error type.

use std::path::PathBuf;

/// Why a scene, shot or task could not be loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A `.zip` archive could not be read, or does not hold exactly one scene file.
    #[error("{path}: {message}")]
    Archive {
        /// The archive.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file's extension names no format this crate reads.
    #[error("{path}: unknown scene format (expected .gltf, .glb, .obj, .zip or .toml)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The glTF parser or validator rejected the file.
    #[error("{path}: invalid glTF: {message}")]
    Gltf {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// The OBJ or MTL parser rejected the file.
    #[error("{path}: invalid OBJ: {message}")]
    Obj {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// The file parsed but holds data that cannot be rendered (indices out of range,
    /// non-finite positions, broken animation keys, ...).
    #[error("{path}: {what}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// Which element (e.g. `mesh "Box" primitive 0`).
        what: String,
        /// What is wrong with it.
        message: String,
    },
    /// A shot or task file is not valid TOML or has wrong keys or values.
    #[error("{path}: {message}")]
    Shot {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the key and line where known.
        message: String,
    },
    /// A `builtin:` model name that does not exist.
    #[error("unknown built-in model \"{name}\" (expected one of: {known})")]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
        /// The names that exist.
        known: String,
    },
    /// An image (texture or environment map) could not be decoded.
    #[error("{path}: cannot decode image: {message}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        message: String,
    },
}

impl SceneError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn malformed(
        path: impl Into<PathBuf>,
        what: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self::Malformed {
            path: path.into(),
            what: what.into(),
            message: message.into(),
        }
    }

    pub(crate) fn shot(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Shot {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = SceneError> = std::result::Result<T, E>;
