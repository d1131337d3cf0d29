//! The bars every verdict of the report is judged by, named once (the
//! findings compute with them and the narrative quotes them), and the
//! [`Verdict`] a claim comes to against them.

use crate::interval::Interval;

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

/// What one claim comes to, a finding's or one defence's on one robot.
/// Where the claim is decided on an interval, only an interval clear of
/// its bar decides it; one that holds the bar is [`Verdict::NotDecided`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The claim holds (a finding reproduces; a defence robustifies).
    Holds,
    /// The claim fails.
    Fails,
    /// Measured and judged, but the interval holds the bar: this many
    /// seeds do not decide.
    NotDecided,
    /// Not judged: runs missing, too few seeds, or nothing to judge against.
    NotJudged,
}

impl Verdict {
    /// A verdict taken on means: `Some(holds)`, or not judged.
    pub fn from_means(holds: Option<bool>) -> Verdict {
        match holds {
            Some(true) => Verdict::Holds,
            Some(false) => Verdict::Fails,
            None => Verdict::NotJudged,
        }
    }

    /// The claim "the quantity lies below `bar`", on its interval: holds
    /// when the whole interval lies below, fails when it lies above, not
    /// decided when it holds the bar, not judged without an interval.
    pub fn below(interval: Option<Interval>, bar: f64) -> Verdict {
        match interval {
            Some(i) if i.below(bar) => Verdict::Holds,
            Some(i) if i.above(bar) => Verdict::Fails,
            Some(_) => Verdict::NotDecided,
            None => Verdict::NotJudged,
        }
    }

    /// The claim "the quantity lies above `bar`", on its interval.
    pub fn above(interval: Option<Interval>, bar: f64) -> Verdict {
        Verdict::below(interval, bar).opposite()
    }

    /// The opposite claim's verdict: holds and fails swap.
    pub fn opposite(self) -> Verdict {
        match self {
            Verdict::Holds => Verdict::Fails,
            Verdict::Fails => Verdict::Holds,
            other => other,
        }
    }

    /// Several claims that must all hold: fails when any decided one
    /// fails, holds when every judged one holds, not decided otherwise;
    /// the not judged are left out (none judged: not judged).
    pub fn all(verdicts: impl IntoIterator<Item = Verdict>) -> Verdict {
        let judged: Vec<Verdict> = verdicts
            .into_iter()
            .filter(|v| *v != Verdict::NotJudged)
            .collect();
        if judged.is_empty() {
            Verdict::NotJudged
        } else if judged.contains(&Verdict::Fails) {
            Verdict::Fails
        } else if judged.iter().all(|v| *v == Verdict::Holds) {
            Verdict::Holds
        } else {
            Verdict::NotDecided
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_verdict_on_an_interval_is_decided_only_clear_of_its_bar() {
        let i = |low, high| Some(Interval { low, high });
        assert_eq!(Verdict::below(i(-0.9, -0.1), 0.0), Verdict::Holds);
        assert_eq!(Verdict::below(i(0.1, 0.9), 0.0), Verdict::Fails);
        assert_eq!(Verdict::below(i(-1.0, 0.88), 0.0), Verdict::NotDecided);
        assert_eq!(Verdict::below(None, 0.0), Verdict::NotJudged);
        assert_eq!(Verdict::above(i(0.5, 0.7), 0.4), Verdict::Holds);
        assert_eq!(Verdict::above(i(0.1, 0.3), 0.4), Verdict::Fails);
        assert_eq!(
            Verdict::above(Some(Interval::UNBOUNDED), 0.4),
            Verdict::NotDecided
        );
    }

    #[test]
    fn claims_that_must_all_hold() {
        use Verdict::*;
        assert_eq!(Verdict::all([Holds, Holds, NotJudged]), Holds);
        assert_eq!(Verdict::all([Holds, NotDecided]), NotDecided);
        assert_eq!(Verdict::all([NotDecided, Fails]), Fails);
        assert_eq!(Verdict::all([NotJudged]), NotJudged);
        assert_eq!(Verdict::all([]), NotJudged);
        assert_eq!(Verdict::from_means(Some(false)), Fails);
    }
}
