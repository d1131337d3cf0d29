//! Which rules of the study a job or an evaluation follows: the paper's
//! *code* (`paper-code`, what made the paper's numbers) or the paper's
//! *text* (`paper-text`, what nudge followed first).
//!
//! The two differ in what reaching a goal does, at which distance the
//! nominal goal counts, how a new layout is placed, when the attacker is
//! penalised and whether the time limit ends an episode as a terminal
//! state. The rules themselves, each with the line of the paper's code it
//! comes from, live in `nudge-actor`'s `protocol` module; this is only the
//! name every role, file and wire message shares.

use std::fmt;
use std::str::FromStr;

use crate::CoreError;

/// The study's protocol.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Protocol {
    /// As the paper's public code (`xylee95/targeted_adversarial_policies`)
    /// ran it, on Safety Gym's `Engine`: the study's main tables.
    #[default]
    PaperCode,
    /// As the paper's text describes it (nudge's first protocol): kept as a
    /// sensitivity table.
    PaperText,
}

impl Protocol {
    /// Both, main one first.
    pub const ALL: [Protocol; 2] = [Protocol::PaperCode, Protocol::PaperText];

    /// d_G of a training job that does not set one: none in `paper-code`
    /// (the scripts draw the two goals from two plain resets), 0.5 in
    /// `paper-text`.
    pub fn default_training_separation(self) -> f32 {
        match self {
            Protocol::PaperCode => 0.0,
            Protocol::PaperText => 0.5,
        }
    }

    /// The name files and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::PaperCode => "paper-code",
            Protocol::PaperText => "paper-text",
        }
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Protocol {
    type Err = CoreError;
    fn from_str(s: &str) -> Result<Self, CoreError> {
        Protocol::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| CoreError::UnknownName {
                what: "protocol",
                name: s.to_string(),
                expected: Protocol::ALL.map(Protocol::name).join(", "),
            })
    }
}

serde_by_name!(Protocol);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_unknown_names_say_what_is_known() {
        for p in Protocol::ALL {
            assert_eq!(p.name().parse::<Protocol>().unwrap(), p);
        }
        let e = "paper".parse::<Protocol>().unwrap_err().to_string();
        assert!(e.contains("paper-code, paper-text"), "{e}");
        assert_eq!(Protocol::default(), Protocol::PaperCode);
    }
}
