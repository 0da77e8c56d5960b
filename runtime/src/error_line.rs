//! One line for an error and its causes, each cause printed once.
//!
//! Guarantees: the line is the error's own message followed by each cause in its chain
//! (`source()`), joined with `": "`, except a cause whose text the line already contains: the
//! runtime's errors name their cause in their own message (`prior FILE: {source}`) and also
//! return it from `source()` for callers that walk the chain, and a cause is shown once either
//! way (`prior FILE: prior checksum mismatch (corrupt file)`, not the cause twice).

use std::error::Error;

/// `error` and its causes as one line, every cause once.
pub fn chain_line(error: &(dyn Error + 'static)) -> String {
    let mut line = error.to_string();
    let mut cause = error.source();
    while let Some(next) = cause {
        let text = next.to_string();
        if !text.is_empty() && !line.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        cause = next.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("disk on fire")]
    struct Root;

    #[derive(Debug, thiserror::Error)]
    #[error("prior a.prior: {source}")]
    struct Shows {
        source: Root,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("reading the prior")]
    struct Hides {
        #[source]
        source: Shows,
    }

    #[test]
    fn a_cause_the_message_shows_is_not_repeated_and_a_hidden_one_is_added() {
        assert_eq!(
            chain_line(&Shows { source: Root }),
            "prior a.prior: disk on fire"
        );
        assert_eq!(
            chain_line(&Hides {
                source: Shows { source: Root }
            }),
            "reading the prior: prior a.prior: disk on fire"
        );
        assert_eq!(chain_line(&Root), "disk on fire");
    }
}
