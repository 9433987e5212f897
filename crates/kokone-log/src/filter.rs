//! Which topics a command takes (`--topics`, `--exclude`): shared by `cut`, `diff`, `export
//! rerun` and [`crate::Recording::retain_topics`].

use crate::error::LogError;

/// Which topics a command takes: those matching an `include` pattern (all when there is none)
/// and no `exclude` pattern. A pattern is a topic name, or a prefix ending in `*` (`/sim/*`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicFilter {
    /// Topics taken (empty: every topic).
    pub include: Vec<String>,
    /// Topics left out.
    pub exclude: Vec<String>,
}

fn pattern_matches(pattern: &str, topic: &str) -> bool {
    match pattern.strip_suffix('*') {
        Some(prefix) => topic.starts_with(prefix),
        None => pattern == topic,
    }
}

impl TopicFilter {
    /// Whether `topic` is taken.
    pub fn matches(&self, topic: &str) -> bool {
        (self.include.is_empty() || self.include.iter().any(|p| pattern_matches(p, topic)))
            && !self.exclude.iter().any(|p| pattern_matches(p, topic))
    }

    /// Refuses a pattern that matches none of `topics` (a misspelt topic).
    pub fn check(&self, topics: &[&str]) -> Result<(), LogError> {
        match self.include.iter().chain(&self.exclude).find(|p| !topics.iter().any(|t| pattern_matches(p, t))) {
            Some(p) => Err(LogError::NoSuchTopic { pattern: p.clone(), topics: topics.join(", ") }),
            None => Ok(()),
        }
    }

    /// Whether it takes every topic.
    pub fn is_everything(&self) -> bool {
        self.include.is_empty() && self.exclude.is_empty()
    }
}
