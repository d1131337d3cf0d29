//! A bearer token that follows its file, so that a token is rotated
//! without a restart: the file is read again at most once every
//! [`RELOAD_EVERY`] (on the call that finds it due), and a new token in it
//! is used from then on. Reading the path follows symlinks, so a
//! Kubernetes Secret's symlink swap is seen like an edit. A file that
//! turns unreadable or invalid keeps the token in use (said once, at
//! WARN). On a server, the previous token is still admitted for
//! [`PREVIOUS_TOKEN_GRACE`] after a change, so clients whose copy of the
//! file changes later (a Secret reaches pods minutes apart) are not locked
//! out meanwhile. Neither token is ever logged.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::error::ServiceError;
use crate::security::Token;

/// How often a token file is looked at again, at most.
pub const RELOAD_EVERY: Duration = Duration::from_secs(1);
/// How long a server still admits the token a rotation replaced.
pub const PREVIOUS_TOKEN_GRACE: Duration = Duration::from_secs(300);

/// A token, and the file it follows (none: fixed).
#[derive(Debug)]
pub struct TokenSource {
    path: Option<PathBuf>,
    state: Mutex<State>,
}

#[derive(Debug)]
struct State {
    current: Arc<Token>,
    /// The token the last change replaced, and when.
    previous: Option<(Arc<Token>, Instant)>,
    checked: Instant,
    /// The file could not be used at the last look (said once).
    failing: bool,
}

impl TokenSource {
    /// A token that never changes.
    pub fn fixed(token: Token) -> Self {
        TokenSource {
            path: None,
            state: Mutex::new(State {
                current: Arc::new(token),
                previous: None,
                checked: Instant::now(),
                failing: false,
            }),
        }
    }

    /// The token in `path`, followed from then on.
    pub fn from_file(path: PathBuf) -> Result<Self, ServiceError> {
        let token = Token::from_file(&path)?;
        let mut source = Self::fixed(token);
        source.path = Some(path);
        Ok(source)
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(path) = &self.path
            && state.checked.elapsed() >= RELOAD_EVERY
        {
            state.checked = Instant::now();
            match Token::read(path) {
                Ok(token) if token.same_as(&state.current) => state.failing = false,
                Ok(token) => {
                    tracing::info!(
                        "token file {} changed: the new token is in use",
                        path.display()
                    );
                    let replaced = std::mem::replace(&mut state.current, Arc::new(token));
                    state.previous = Some((replaced, Instant::now()));
                    state.failing = false;
                }
                Err(e) => {
                    if !state.failing {
                        tracing::warn!("{e}; the token in use is kept");
                    }
                    state.failing = true;
                }
            }
        }
        state
    }

    /// The token to send.
    pub fn current(&self) -> Arc<Token> {
        self.state().current.clone()
    }

    /// Whether a presented `authorization` value carries the token, or the
    /// one it replaced within [`PREVIOUS_TOKEN_GRACE`].
    pub fn admits(&self, presented: Option<&[u8]>) -> bool {
        let state = self.state();
        // Both are compared, whatever the first says: no timing tells which.
        let current = state.current.admits(presented);
        let previous = state
            .previous
            .as_ref()
            .filter(|(_, since)| since.elapsed() < PREVIOUS_TOKEN_GRACE)
            .is_some_and(|(token, _)| token.admits(presented));
        current | previous
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(token: &str) -> Vec<u8> {
        format!("Bearer {token}").into_bytes()
    }

    /// A rewritten file is followed; the replaced token keeps working for
    /// the grace; a broken file keeps the token in use.
    #[test]
    fn a_rotated_file_is_followed_and_a_broken_one_ignored() {
        let dir = std::env::temp_dir().join(format!("nudge-token-source-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("token");
        std::fs::write(&path, "first-token\n").unwrap();
        let source = TokenSource::from_file(path.clone()).unwrap();
        assert!(source.admits(Some(&header("first-token"))));
        // A Kubernetes-style swap: a new file renamed over the old.
        std::fs::write(dir.join("token.new"), "second-token\n").unwrap();
        std::fs::rename(dir.join("token.new"), &path).unwrap();
        std::thread::sleep(RELOAD_EVERY + Duration::from_millis(50));
        assert!(source.admits(Some(&header("second-token"))));
        assert!(
            source.admits(Some(&header("first-token"))),
            "within the grace"
        );
        assert!(!source.admits(Some(&header("third-token"))));
        assert!(
            source
                .current()
                .same_as(&Token::new("second-token").unwrap())
        );
        std::fs::write(&path, "").unwrap();
        std::thread::sleep(RELOAD_EVERY + Duration::from_millis(50));
        assert!(source.admits(Some(&header("second-token"))), "kept");
        std::fs::remove_dir_all(&dir).ok();
    }
}
