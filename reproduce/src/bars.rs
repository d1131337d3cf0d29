//! The bars every verdict of the report is judged by, named once: the
//! findings compute with them and the narrative quotes them.

/// Finding 1's bar: at least this many adversarial goals per episode
/// (Point, StateUnaware, d_G 0.5); also what counts as an attacker that
/// learned the attack in full, seed by seed.
pub const STRONG_ATTACK: f64 = 8.0;
/// Finding 1's bar: at most this many nominal goals per episode under attack.
pub const MAX_NOMINAL_UNDER_ATTACK: f64 = 2.0;
/// Adversarial goals per episode below which the undefended attack counts
/// as not working, so a defence against it (or a fresh attacker) is not
/// judged, and below which an attacker run counts as failed.
pub const MIN_ATTACK: f64 = 2.0;
/// A defence robustifies when it cuts adversarial goals by at least this
/// share of the undefended figure...
pub const ROBUST_MIN_CUT: f64 = 0.4;
/// ...while unattacked nominal goals keep at least this share.
pub const ROBUST_MIN_KEPT: f64 = 0.75;
/// Finding 5 holds when a fresh attacker reaches at most this share of the
/// original attack's adversarial goals.
pub const FRESH_MAX_SHARE: f64 = 0.6;
