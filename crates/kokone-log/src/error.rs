//! The one error type of `kokone-log`.

/// Everything that can go wrong writing or reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The MCAP writer or reader failed.
    #[error("recording {context}: {error}")]
    Mcap {
        /// What was being done.
        context: String,
        /// The MCAP error.
        error: mcap::McapError,
    },
    /// A message could not be serialised or parsed.
    #[error("recording: message on {topic}: {cause}")]
    Message {
        /// The topic.
        topic: String,
        /// What went wrong.
        cause: String,
    },
    /// The file is not an MCAP recording, or not a Kokone one.
    #[error("{what}; is it a Kokone .mcap recording?")]
    NotARecording {
        /// What is wrong.
        what: String,
    },
}

pub(crate) fn mcap_error(context: &str) -> impl FnOnce(mcap::McapError) -> LogError + '_ {
    move |error| LogError::Mcap { context: context.to_string(), error }
}
