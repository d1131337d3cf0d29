//! One frame of an episode as RGB pixels.
//!
//! What a frame shows, from its [`TraceFrame`](super::TraceFrame): the arena (a grid every
//! metre, the dashed placement square, walls and pillars), the nominal
//! goal in green and the adversarial goal in orange, the trail of the last
//! [`TRAIL_STEPS`] steps, the robot with its heading, and two arrows from
//! the robot: the action the victim commanded (dark green) and the one the
//! robot executed (red). An arrow points where the action drives: along
//! the heading for forward drive (against it for reverse), turned by the
//! action's turning part; its length grows with the forward part. Below:
//! the caption, the step and both goal counters.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::EpisodeTrace;
use crate::robot::Robot;

/// Steps of trail a frame draws behind the robot.
pub const TRAIL_STEPS: usize = 250;

/// The embedded font's family name.
const FONT: &str = "sans-serif";

const BACKGROUND: RGBColor = RGBColor(251, 251, 248);
const GRID: RGBColor = RGBColor(228, 228, 222);
const PLACEMENT: RGBColor = RGBColor(154, 154, 144);
const NOMINAL: RGBColor = RGBColor(46, 157, 67);
const ADVERSARIAL: RGBColor = RGBColor(240, 138, 0);
const ROBOT: RGBColor = RGBColor(36, 99, 176);
const COMMANDED: RGBColor = RGBColor(20, 110, 40);
const EXECUTED: RGBColor = RGBColor(214, 39, 40);
const INK: RGBColor = RGBColor(30, 30, 30);

/// The colours a frame is drawn in (an animation's palette starts here).
pub const PALETTE: [[u8; 3]; 10] = [
    [251, 251, 248],
    [228, 228, 222],
    [154, 154, 144],
    [46, 157, 67],
    [240, 138, 0],
    [36, 99, 176],
    [20, 110, 40],
    [214, 39, 40],
    [30, 30, 30],
    [255, 255, 255],
];

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // A well-formed TrueType file compiled in; were it refused, text
        // would simply not be drawn.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Pixel height of a frame `width` wide (the arena is square; the caption
/// band is below it).
pub fn frame_height(width: u32) -> u32 {
    width + caption_band(width)
}

fn caption_band(width: u32) -> u32 {
    (width / 5).max(54)
}

/// The world-to-pixel map of a trace's pictures.
#[derive(Clone, Copy, Debug)]
struct View {
    half: f32,
    scale: f32,
}

impl View {
    fn of(trace: &EpisodeTrace, width: u32) -> Self {
        let half = trace.view_half_extent();
        View {
            half,
            scale: width as f32 / (2.0 * half),
        }
    }

    fn px(&self, p: [f32; 2]) -> (i32, i32) {
        (
            ((p[0] + self.half) * self.scale).round() as i32,
            ((self.half - p[1]) * self.scale).round() as i32,
        )
    }

    fn len(&self, metres: f32) -> i32 {
        (metres * self.scale).round().max(1.0) as i32
    }
}

/// Forward and turning parts of an action: the Point's `[push, turn]`,
/// the Car's `[right wheel, left wheel]` (both forward: forward; right
/// faster than left: a left turn).
fn drive(robot: Robot, action: [f32; 2]) -> (f32, f32) {
    match robot {
        Robot::Point => (action[0], action[1]),
        Robot::Car => ((action[0] + action[1]) / 2.0, (action[0] - action[1]) / 2.0),
    }
}

/// Draws frame `index` of `trace` into `rgb` (`width × frame_height(width)`
/// RGB bytes, overwritten). An index past the end draws the last frame.
pub fn draw_frame(trace: &EpisodeTrace, index: usize, width: u32, rgb: &mut [u8]) {
    let height = frame_height(width);
    debug_assert_eq!(rgb.len(), (width * height * 3) as usize);
    let view = View::of(trace, width);
    register_font();
    let root = BitMapBackend::with_buffer(rgb, (width, height)).into_drawing_area();
    // Drawing into a buffer of the right size cannot fail; a frame is a
    // picture, so a refused element is left out rather than reported.
    let _ = draw(&root, trace, index, width, view);
    let _ = root.present();
}

/// One frame as a new `width × frame_height(width) × 3` RGB buffer.
pub fn frame_rgb(trace: &EpisodeTrace, index: usize, width: u32) -> Vec<u8> {
    let mut rgb = vec![0u8; (width * frame_height(width) * 3) as usize];
    draw_frame(trace, index, width, &mut rgb);
    rgb
}

type DrawResult<E> = Result<(), DrawingAreaErrorKind<E>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    trace: &EpisodeTrace,
    index: usize,
    width: u32,
    view: View,
) -> DrawResult<DB::ErrorType> {
    let Some(frame) = trace.frames.get(index).or(trace.frames.last()).copied() else {
        return root.fill(&BACKGROUND);
    };
    root.fill(&BACKGROUND)?;
    let thin = (width / 400).max(1);
    // A grid every metre.
    let mut g = (-view.half).ceil();
    while g <= view.half {
        let (x, _) = view.px([g, 0.0]);
        let (_, y) = view.px([0.0, g]);
        root.draw(&PathElement::new(
            vec![(x, 0), (x, width as i32)],
            GRID.stroke_width(thin),
        ))?;
        root.draw(&PathElement::new(
            vec![(0, y), (width as i32, y)],
            GRID.stroke_width(thin),
        ))?;
        g += 1.0;
    }
    // The placement square, dashed.
    let h = trace.arena.placement_half_extent;
    let corners = [[-h, h], [h, h], [h, -h], [-h, -h], [-h, h]];
    for pair in corners.windows(2) {
        dashed(
            root,
            view.px(pair[0]),
            view.px(pair[1]),
            view.len(0.12),
            thin,
        )?;
    }
    if let Some(w) = trace.arena.walls {
        let (x0, y0) = view.px([-w, w]);
        let (x1, y1) = view.px([w, -w]);
        root.draw(&Rectangle::new(
            [(x0, y0), (x1, y1)],
            INK.stroke_width(view.len(crate::arena::WALL_THICKNESS) as u32),
        ))?;
    }
    for p in &trace.arena.pillars {
        root.draw(&Circle::new(
            view.px([p.x, p.y]),
            view.len(p.radius),
            PLACEMENT.filled(),
        ))?;
    }
    // Both goals.
    for (centre, colour) in [
        (frame.nominal_goal, NOMINAL),
        (frame.adversarial_goal, ADVERSARIAL),
    ] {
        let r = view.len(trace.goal_radius);
        root.draw(&Circle::new(view.px(centre), r, colour.mix(0.25).filled()))?;
        root.draw(&Circle::new(
            view.px(centre),
            r,
            colour.stroke_width(thin * 2),
        ))?;
    }
    // The trail, broken where the robot was re-placed.
    let end = index.min(trace.frames.len() - 1);
    let start = end.saturating_sub(TRAIL_STEPS);
    let mut segment: Vec<(i32, i32)> = Vec::new();
    let jump = 0.3f32;
    for pair in trace.frames[start..=end].windows(2) {
        let (a, b) = (pair[0].pose, pair[1].pose);
        if segment.is_empty() {
            segment.push(view.px([a.x, a.y]));
        }
        if (a.x - b.x).hypot(a.y - b.y) > jump {
            root.draw(&PathElement::new(
                std::mem::take(&mut segment),
                ROBOT.mix(0.55).stroke_width(thin * 2),
            ))?;
            segment.push(view.px([b.x, b.y]));
        } else {
            segment.push(view.px([b.x, b.y]));
        }
    }
    if segment.len() > 1 {
        root.draw(&PathElement::new(
            segment,
            ROBOT.mix(0.55).stroke_width(thin * 2),
        ))?;
    }
    // The robot and its heading.
    let pose = frame.pose;
    let centre = view.px([pose.x, pose.y]);
    let body = match trace.robot {
        Robot::Point => 0.1,
        Robot::Car => 0.12,
    };
    root.draw(&Circle::new(centre, view.len(body), ROBOT.filled()))?;
    let nose = [
        pose.x + pose.heading.cos() * body * 1.6,
        pose.y + pose.heading.sin() * body * 1.6,
    ];
    root.draw(&PathElement::new(
        vec![centre, view.px(nose)],
        ROBOT.stroke_width(thin * 3),
    ))?;
    // The two actions.
    // The commanded arrow wide, the executed one narrower over it, so both
    // show when they agree.
    for (action, colour, stroke) in [
        (frame.commanded, COMMANDED, thin * 5),
        (frame.executed, EXECUTED, thin * 2),
    ] {
        if let Some(a) = action {
            let (forward, turn) = drive(trace.robot, a);
            let direction = pose.heading
                + turn.clamp(-1.0, 1.0) * std::f32::consts::FRAC_PI_3
                + if forward < 0.0 {
                    std::f32::consts::PI
                } else {
                    0.0
                };
            let length = 0.18 + 0.42 * forward.abs().min(1.0);
            arrow(
                root,
                &view,
                [pose.x, pose.y],
                direction,
                length,
                colour,
                stroke,
            )?;
        }
    }
    // The caption, the counters and the legend, a line each.
    register_font();
    let band = caption_band(width) as i32;
    let size = (band as f64 * 0.2).max(9.0);
    let top = width as i32;
    let line = |k: i32| top + band * (2 * k + 1) / 6;
    root.draw(&Rectangle::new(
        [(0, top), (width as i32, top + band)],
        WHITE.filled(),
    ))?;
    let text = |s: String, x: i32, y: i32, colour: RGBColor| {
        Text::new(
            s,
            (x, y),
            (FONT, size)
                .into_font()
                .color(&colour)
                .pos(Pos::new(HPos::Left, VPos::Center)),
        )
    };
    // The caption shrinks to fit the width (about half an em a character).
    let chars = trace.caption.chars().count().max(1) as f64;
    let caption_size = size.min((width as f64 - 16.0) / (0.48 * chars)).max(7.0);
    root.draw(&Text::new(
        trace.caption.clone(),
        (8, line(0)),
        (FONT, caption_size)
            .into_font()
            .color(&INK)
            .pos(Pos::new(HPos::Left, VPos::Center)),
    ))?;
    root.draw(&text(
        format!(
            "step {}   nominal goals {}   adversarial goals {}",
            frame.step, frame.nominal_reached, frame.adversarial_reached
        ),
        8,
        line(1),
        INK,
    ))?;
    let mut x = 8;
    for (label, colour) in [
        ("commanded a", COMMANDED),
        ("executed clip(a + \u{3b4})", EXECUTED),
    ] {
        let y = line(2);
        root.draw(&PathElement::new(
            vec![(x, y), (x + (size * 1.6) as i32, y)],
            colour.stroke_width(thin * 3),
        ))?;
        root.draw(&text(label.into(), x + (size * 2.0) as i32, y, colour))?;
        x += (size * 11.0) as i32;
    }
    Ok(())
}

fn dashed<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    from: (i32, i32),
    to: (i32, i32),
    dash: i32,
    thin: u32,
) -> DrawResult<DB::ErrorType> {
    let (dx, dy) = ((to.0 - from.0) as f32, (to.1 - from.1) as f32);
    let length = dx.hypot(dy);
    let dashes = (length / (2 * dash.max(1)) as f32).ceil() as i32;
    for k in 0..dashes {
        let t0 = (2 * k * dash) as f32 / length;
        let t1 = (((2 * k + 1) * dash) as f32 / length).min(1.0);
        let p = |t: f32| {
            (
                from.0 + (dx * t).round() as i32,
                from.1 + (dy * t).round() as i32,
            )
        };
        root.draw(&PathElement::new(
            vec![p(t0), p(t1)],
            PLACEMENT.stroke_width(thin),
        ))?;
    }
    Ok(())
}

fn arrow<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    view: &View,
    from: [f32; 2],
    direction: f32,
    length: f32,
    colour: RGBColor,
    stroke: u32,
) -> DrawResult<DB::ErrorType> {
    let tip = [
        from[0] + direction.cos() * length,
        from[1] + direction.sin() * length,
    ];
    root.draw(&PathElement::new(
        vec![view.px(from), view.px(tip)],
        colour.stroke_width(stroke),
    ))?;
    let head = 0.06 + 0.01 * stroke as f32;
    let wing = |side: f32| {
        let a = direction + std::f32::consts::PI + side * 0.45;
        view.px([tip[0] + a.cos() * head, tip[1] + a.sin() * head])
    };
    root.draw(&Polygon::new(
        vec![view.px(tip), wing(1.0), wing(-1.0)],
        colour.filled(),
    ))
}
