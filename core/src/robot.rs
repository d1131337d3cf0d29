//! Which robot a job drives: a name every crate speaks, with no physics
//! behind it (the simulator keeps the physical constants, so that the
//! learner and the checkpoint files can name a robot without linking the
//! physics engine).

use std::fmt;
use std::str::FromStr;

use crate::CoreError;

/// Which robot an environment drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Robot {
    /// A disk pushed along its heading, with a turning-rate servo.
    Point,
    /// A differential-drive car: two driven wheels and a free caster.
    Car,
}

impl Robot {
    /// Both robots, in a fixed order.
    pub const ALL: [Robot; 2] = [Robot::Point, Robot::Car];

    /// The lowercase name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Robot::Point => "point",
            Robot::Car => "car",
        }
    }

    /// Length of one environment step (s): Safety Gym steps MuJoCo ten
    /// frames per env step, and each robot's model sets its own timestep
    /// (`point.xml` 0.002 s, `car.xml` 0.004 s). The sensors report SI
    /// units over this time base.
    pub fn step_seconds(self) -> f32 {
        // 10 × 0.002 s and 10 × 0.004 s, written out so that the value is
        // exact in f32.
        match self {
            Robot::Point => 0.02,
            Robot::Car => 0.04,
        }
    }
}

impl fmt::Display for Robot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Robot {
    type Err = CoreError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Robot::ALL
            .into_iter()
            .find(|r| r.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| CoreError::UnknownName {
                what: "robot",
                name: s.to_string(),
                expected: Robot::ALL.map(Robot::name).join(", "),
            })
    }
}

// A robot is its name in files (`"point"`, `"car"`).
serde_by_name!(Robot);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_back_and_unknown_ones_say_what_is_known() {
        for r in Robot::ALL {
            assert_eq!(r.name().parse::<Robot>().unwrap(), r);
        }
        assert_eq!("CAR".parse::<Robot>().unwrap(), Robot::Car);
        let e = "boat".parse::<Robot>().unwrap_err().to_string();
        assert!(e.contains("\"boat\"") && e.contains("point, car"), "{e}");
    }
}
