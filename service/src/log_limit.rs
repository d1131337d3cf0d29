//! Repeated warnings, rate-limited: a warning logged in a retry loop (an
//! actor waiting for a policy server of the right width, a learner that
//! cannot be reached) would otherwise fill a log at several lines a
//! second. Each call site speaks at most once per [`QUIET_FOR`], and the
//! line it writes then says how many it held back.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How long a call site stays quiet after it spoke.
pub const QUIET_FOR: Duration = Duration::from_secs(10);

/// Most call sites remembered (they are `'static` strings in the code: a
/// bound only against a bug).
const MAX_SITES: usize = 256;

static SITES: Mutex<Option<HashMap<&'static str, (Instant, u64)>>> = Mutex::new(None);

/// Whether the call site `site` may log now: `Some(n)` with the number of
/// lines it held back since it last spoke, `None` to stay quiet.
pub fn allow(site: &'static str) -> Option<u64> {
    let mut sites = SITES.lock().unwrap_or_else(|e| e.into_inner());
    let sites = sites.get_or_insert_with(HashMap::new);
    let now = Instant::now();
    match sites.get_mut(site) {
        Some((last, held)) if now.duration_since(*last) < QUIET_FOR => {
            *held += 1;
            None
        }
        Some((last, held)) => {
            *last = now;
            Some(std::mem::take(held))
        }
        None => {
            if sites.len() < MAX_SITES {
                sites.insert(site, (now, 0));
            }
            Some(0)
        }
    }
}

/// `tracing::warn!` at most once per [`QUIET_FOR`] for this call site,
/// adding how many lines it held back.
#[macro_export]
macro_rules! warn_limited {
    ($($arg:tt)+) => {
        if let Some(held) = $crate::log_limit::allow(concat!(file!(), ":", line!())) {
            let text = format!($($arg)+);
            if held > 0 {
                tracing::warn!("{text} ({held} more like it in the last {}s)", $crate::log_limit::QUIET_FOR.as_secs());
            } else {
                tracing::warn!("{text}");
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_site_speaks_once_then_counts_what_it_held_back() {
        assert_eq!(allow("test-site"), Some(0));
        for _ in 0..5 {
            assert_eq!(allow("test-site"), None);
        }
        assert_eq!(allow("another-site"), Some(0));
        let mut sites = SITES.lock().unwrap();
        let entry = sites.as_mut().unwrap().get_mut("test-site").unwrap();
        entry.0 -= QUIET_FOR;
        drop(sites);
        assert_eq!(allow("test-site"), Some(5));
    }
}
