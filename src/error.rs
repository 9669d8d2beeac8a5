//! The crate's error type. Every variant names what went wrong with the values involved;
//! paths come last in the message.

use std::path::PathBuf;

/// Everything that can go wrong in linemap.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{action}: {source}: {}", path.display())]
    Io {
        /// What was being done ("reading", "writing", ...).
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
        /// The file.
        path: PathBuf,
    },
    /// A line of an input file could not be parsed.
    #[error("line {line}, field {field}: {reason}: {}", path.display())]
    Parse {
        /// 1-based line number.
        line: usize,
        /// The field that failed (name or 1-based position).
        field: String,
        /// What was expected and what was found.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The input holds nothing usable.
    #[error("{reason}: {}", path.display())]
    EmptyInput {
        /// What was missing.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// The input cannot be read as any supported format.
    #[error("unsupported input: {reason}: {}", path.display())]
    Unsupported {
        /// Why.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// A bag (ROS 2 or ROS 1) cannot be read as asked (topic, schema, encoding, transforms, damage).
    #[error("bag: {reason}: {}", path.display())]
    Bag {
        /// What was expected and what was found, with the topic and message index or
        /// byte offset.
        reason: String,
        /// The file.
        path: PathBuf,
    },
    /// A configuration file or value is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A method cannot run on this input.
    #[error("method {method}: {reason}")]
    Method {
        /// The method's name.
        method: &'static str,
        /// Why it cannot run.
        reason: String,
    },
    /// A stage ran out of a configured limit.
    #[error("{what}: {} the limit of {limit} (raise {setting} in the config)", over_text(*got))]
    Limit {
        /// What was counted.
        what: &'static str,
        /// The value needed.
        got: u64,
        /// The configured limit.
        limit: u64,
        /// The config key to change.
        setting: &'static str,
    },
    /// Building an input panicked (a bug): caught, so a batch goes on past it.
    #[error("the build panicked (a bug in linemap; please report it): {message}: {}", path.display())]
    Panicked {
        /// The panic's message.
        message: String,
        /// The input being built.
        path: PathBuf,
    },
    /// Some inputs of a batch build failed (each was reported as it failed).
    #[error("{failed} of {total} inputs failed (see {})", summary.display())]
    Batch {
        /// Inputs that failed.
        failed: usize,
        /// Inputs in the batch.
        total: usize,
        /// The batch summary file.
        summary: std::path::PathBuf,
    },
    /// A cluster plan cannot be used as asked (an input changed since planning, a task
    /// index out of range, a task without a result), with the task and file named.
    #[error("plan: {reason}: {}", path.display())]
    Plan {
        /// What is wrong, with the task, the input and the values involved.
        reason: String,
        /// The plan file.
        path: PathBuf,
    },
    /// An output of a build is in an output set that is not whole (a file of the set
    /// removed or changed by hand): refused rather than read beside files of another run.
    #[error("output set not whole: {reason}: {}", path.display())]
    NotWhole {
        /// What is missing or differs, with the sizes or hashes.
        reason: String,
        /// The output asked for.
        path: PathBuf,
    },
    /// Rendering or encoding an image failed.
    #[error("image: {0}")]
    Image(String),
    /// An error of a stage that does not know the file, with the input file it ran on.
    #[error("{source}: {}", path.display())]
    InFile {
        /// The error.
        source: Box<Error>,
        /// The input file.
        path: PathBuf,
    },
}

impl Error {
    /// This error with the input file `path` named, for the variants that do not name
    /// one (limits, methods, images); others are returned as they are.
    pub fn in_file(self, path: &std::path::Path) -> Error {
        match self {
            Error::Limit { .. } | Error::Method { .. } | Error::Image(_) => Error::InFile {
                source: Box::new(self),
                path: path.to_path_buf(),
            },
            other => other,
        }
    }
}

/// A count over a limit, for a message: "N exceeds", and for a saturated count
/// (`u64::MAX`) "too many to count, over".
fn over_text(n: u64) -> String {
    if n == u64::MAX {
        "too many to count, over".into()
    } else {
        format!("{n} exceeds")
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
