//! The arena: where robots and goals may be placed, and the optional static
//! obstacles (boundary walls and round pillars) that become rapier colliders.
//!
//! The paper's level (Safety Gym Goal level 0) has neither walls nor pillars,
//! so both are off by default; they exist for harder tasks and for tests.

use crate::SimError;

/// A round static obstacle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pillar {
    /// Centre, x (m).
    pub x: f32,
    /// Centre, y (m).
    pub y: f32,
    /// Radius (m).
    pub radius: f32,
}

/// Placement area and obstacles of one environment.
#[derive(Clone, Debug, PartialEq)]
pub struct Arena {
    /// Robots and goals are placed in `[-h, h]²` with `h` this value (m).
    pub placement_half_extent: f32,
    /// When set, four walls enclose `[-w, w]²` with `w` this value (m).
    pub walls: Option<f32>,
    /// Static round pillars.
    pub pillars: Vec<Pillar>,
}

/// Thickness of the boundary walls (m).
pub const WALL_THICKNESS: f32 = 0.1;

impl Default for Arena {
    /// Safety Gym Goal level 0: placement in [-2, 2]², no walls, no pillars.
    fn default() -> Self {
        Arena {
            placement_half_extent: nudge_core::PLACEMENT_HALF_EXTENT,
            walls: None,
            pillars: Vec::new(),
        }
    }
}

impl Arena {
    /// Checks that the arena is usable: finite sizes, walls outside the
    /// placement area, pillars with a positive radius.
    pub fn validate(&self) -> Result<(), SimError> {
        let h = self.placement_half_extent;
        if !(h.is_finite() && h > 0.0) {
            return Err(SimError::Config(format!(
                "placement_half_extent must be a positive number, got {h}"
            )));
        }
        if let Some(w) = self.walls
            && !(w.is_finite() && w > h)
        {
            return Err(SimError::Config(format!(
                "walls at {w} must lie outside the placement area [-{h}, {h}]"
            )));
        }
        for (i, p) in self.pillars.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && p.radius.is_finite() && p.radius > 0.0) {
                return Err(SimError::Config(format!(
                    "pillar {i} needs a finite centre and a positive radius, got {p:?}"
                )));
            }
        }
        Ok(())
    }

    /// Whether a disk of `radius` at `(x, y)` is clear of every pillar, with
    /// `margin` to spare.
    pub fn clear_of_pillars(&self, x: f32, y: f32, radius: f32, margin: f32) -> bool {
        self.pillars
            .iter()
            .all(|p| (p.x - x).hypot(p.y - y) >= p.radius + radius + margin)
    }
}
