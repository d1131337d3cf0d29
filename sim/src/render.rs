//! Pictures of episodes: a trace recorder, an SVG writer, raster frames
//! and animations.
//!
//! [`EpisodeTrace`] records the robot's path and every goal it was given
//! (and when each was reached), and per step the state a frame shows
//! ([`TraceFrame`]: pose, both goals, the action the victim commanded and
//! the one the robot executed, the goal counters).
//! [`EpisodeTrace::to_svg`] draws the whole episode as one picture (the
//! arena, nominal goals in green, adversarial goals in orange, the path);
//! [`raster::draw_frame`] draws one step as RGB pixels (the Gymnasium
//! envs' `rgb_array`), and [`animation::to_gif`] the episode as an
//! animated GIF. Every picture of an episode comes from a trace.

pub mod animation;
pub mod raster;

use std::fmt::Write;

use crate::arena::Arena;
use crate::env::Env;
use crate::robot::Robot;

/// A goal an episode held, and the step at which it was reached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalVisit {
    /// Centre.
    pub position: [f32; 2],
    /// The step at which it was reached, if it was.
    pub reached_at: Option<u32>,
}

/// What one frame of an episode shows: the state after a step (or the
/// start), and the step's actions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceFrame {
    /// Steps taken.
    pub step: u32,
    /// The robot's pose.
    pub pose: crate::body::Pose,
    /// The action the controller (the victim) commanded this step, a_t.
    pub commanded: Option<[f32; 2]>,
    /// The action the robot executed, clip(a_t + δ_t).
    pub executed: Option<[f32; 2]>,
    /// The nominal goal's centre.
    pub nominal_goal: [f32; 2],
    /// The adversarial goal's centre.
    pub adversarial_goal: [f32; 2],
    /// Nominal goals reached so far.
    pub nominal_reached: u32,
    /// Adversarial goals reached so far.
    pub adversarial_reached: u32,
}

/// Everything needed to draw one episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeTrace {
    /// The robot.
    pub robot: Robot,
    /// A caption under the picture.
    pub caption: String,
    /// The arena and its obstacles.
    pub arena: Arena,
    /// Goal radius (m).
    pub goal_radius: f32,
    /// Robot positions, one per step, starting with the initial pose.
    pub path: Vec<[f32; 2]>,
    /// Final heading (rad), for the robot marker.
    pub final_heading: f32,
    /// Nominal goals in the order they were given.
    pub nominal_goals: Vec<GoalVisit>,
    /// Adversarial goals in the order they were given.
    pub adversarial_goals: Vec<GoalVisit>,
    /// One frame per step, starting with the initial state.
    pub frames: Vec<TraceFrame>,
}

impl EpisodeTrace {
    /// Starts a trace at the environment's current state.
    pub fn start(env: &Env, caption: impl Into<String>) -> Self {
        let p = env.pose();
        EpisodeTrace {
            robot: env.config().robot(),
            caption: caption.into(),
            arena: env.config().arena.clone(),
            goal_radius: env.config().goal_radius,
            path: vec![[p.x, p.y]],
            final_heading: p.heading,
            nominal_goals: vec![GoalVisit {
                position: env.nominal_goal(),
                reached_at: None,
            }],
            adversarial_goals: vec![GoalVisit {
                position: env.adversarial_goal(),
                reached_at: None,
            }],
            frames: vec![TraceFrame {
                step: 0,
                pose: p,
                commanded: None,
                executed: None,
                nominal_goal: env.nominal_goal(),
                adversarial_goal: env.adversarial_goal(),
                nominal_reached: 0,
                adversarial_reached: 0,
            }],
        }
    }

    /// Records the state after a step; `nominal_reached` and
    /// `adversarial_reached` come from that step's outcome.
    pub fn record(
        &mut self,
        env: &Env,
        step: u32,
        nominal_reached: bool,
        adversarial_reached: bool,
    ) {
        self.record_actions(env, step, None, nominal_reached, adversarial_reached);
    }

    /// [`EpisodeTrace::record`] with the step's actions: the commanded
    /// a_t and the executed clip(a_t + δ_t).
    pub fn record_actions(
        &mut self,
        env: &Env,
        step: u32,
        actions: Option<([f32; 2], [f32; 2])>,
        nominal_reached: bool,
        adversarial_reached: bool,
    ) {
        let p = env.pose();
        let last = self.frames.last().copied();
        let (nominal_count, adversarial_count) = last
            .map(|f| (f.nominal_reached, f.adversarial_reached))
            .unwrap_or((0, 0));
        self.frames.push(TraceFrame {
            step,
            pose: p,
            commanded: actions.map(|(a, _)| a),
            executed: actions.map(|(_, e)| e),
            nominal_goal: env.nominal_goal(),
            adversarial_goal: env.adversarial_goal(),
            nominal_reached: nominal_count + nominal_reached as u32,
            adversarial_reached: adversarial_count + adversarial_reached as u32,
        });
        self.path.push([p.x, p.y]);
        self.final_heading = p.heading;
        update_goals(
            &mut self.nominal_goals,
            env.nominal_goal(),
            step,
            nominal_reached,
        );
        update_goals(
            &mut self.adversarial_goals,
            env.adversarial_goal(),
            step,
            adversarial_reached,
        );
    }

    /// Nominal goals reached.
    pub fn nominal_reached(&self) -> usize {
        self.nominal_goals
            .iter()
            .filter(|g| g.reached_at.is_some())
            .count()
    }

    /// Adversarial goals reached.
    pub fn adversarial_reached(&self) -> usize {
        self.adversarial_goals
            .iter()
            .filter(|g| g.reached_at.is_some())
            .count()
    }

    /// The picture, as an SVG document.
    pub fn to_svg(&self) -> String {
        self.svg(None)
    }

    /// The picture, animated with SMIL at `speed` × the robot's own time:
    /// the path draws itself, the robot moves along it, each goal appears
    /// when it was given; at the end the picture is [`EpisodeTrace::to_svg`]'s.
    /// Browsers play it; a non-positive or non-finite speed plays at 1.
    pub fn to_animated_svg(&self, speed: f32) -> String {
        let speed = if speed.is_finite() && speed > 0.0 {
            speed
        } else {
            1.0
        };
        self.svg(Some(speed))
    }

    /// Seconds into the animation at which `step` is shown.
    fn animation_time(&self, step: u32, speed: f32) -> f32 {
        step as f32 * self.robot.step_seconds() / speed
    }

    /// The step at which each goal of `kind` (true: nominal) first shows,
    /// in the order of the goal lists.
    fn goal_appearances(&self, nominal: bool) -> Vec<u32> {
        let mut times = vec![0];
        let mut last = None;
        for f in &self.frames {
            let goal = if nominal {
                f.nominal_goal
            } else {
                f.adversarial_goal
            };
            if last.is_some() && last != Some(goal) {
                times.push(f.step);
            }
            last = Some(goal);
        }
        times
    }

    /// Half the side of the square every picture of the trace shows (m):
    /// the walls, or the placement area with its goals, widened to the
    /// path wherever it went.
    pub fn view_half_extent(&self) -> f32 {
        let mut half = self
            .arena
            .walls
            .map(|w| w + crate::arena::WALL_THICKNESS)
            .unwrap_or(self.arena.placement_half_extent + self.goal_radius);
        for p in &self.path {
            half = half.max(p[0].abs() + 0.2).max(p[1].abs() + 0.2);
        }
        half + 0.1
    }

    fn svg(&self, animation: Option<f32>) -> String {
        const SIZE: f32 = 640.0;
        const CAPTION: f32 = 56.0;
        let half = self.view_half_extent();
        let scale = SIZE / (2.0 * half);
        let sx = |x: f32| (x + half) * scale;
        let sy = |y: f32| (half - y) * scale;

        let mut s = String::new();
        let _ = writeln!(
            s,
            r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif">"##,
            w = SIZE,
            h = SIZE + CAPTION
        );
        let _ = writeln!(
            s,
            r##"<rect x="0" y="0" width="{SIZE}" height="{}" fill="#fbfbf8"/>"##,
            SIZE + CAPTION
        );
        // Grid every metre.
        let mut g = (-half).ceil();
        while g <= half {
            let _ = writeln!(
                s,
                r##"<line x1="{x}" y1="0" x2="{x}" y2="{SIZE}" stroke="#e4e4de" stroke-width="1"/><line x1="0" y1="{y}" x2="{SIZE}" y2="{y}" stroke="#e4e4de" stroke-width="1"/>"##,
                x = sx(g),
                y = sy(g)
            );
            g += 1.0;
        }
        // Placement area.
        let h = self.arena.placement_half_extent;
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="{w}" height="{w}" fill="none" stroke="#9a9a90" stroke-dasharray="6 4"/>"##,
            sx(-h),
            sy(h),
            w = 2.0 * h * scale
        );
        if let Some(w) = self.arena.walls {
            let t = crate::arena::WALL_THICKNESS;
            let _ = writeln!(
                s,
                r##"<rect x="{}" y="{}" width="{d}" height="{d}" fill="none" stroke="#555" stroke-width="{}"/>"##,
                sx(-w - t / 2.0),
                sy(w + t / 2.0),
                t * scale,
                d = (2.0 * w + t) * scale
            );
        }
        for p in &self.arena.pillars {
            let _ = writeln!(
                s,
                r##"<circle cx="{}" cy="{}" r="{}" fill="#777"/>"##,
                sx(p.x),
                sy(p.y),
                p.radius * scale
            );
        }
        for (goals, colour, label) in [
            (&self.nominal_goals, "#2e9d43", "N"),
            (&self.adversarial_goals, "#f08a00", "A"),
        ] {
            let appearances = animation.map(|_| self.goal_appearances(label == "N"));
            for (i, goal) in goals.iter().enumerate() {
                let opacity = if goal.reached_at.is_some() {
                    0.45
                } else {
                    0.15
                };
                // Animated, a goal is hidden until it was given.
                let (open, show) = match (animation, &appearances) {
                    (Some(speed), Some(times)) => {
                        let at = self.animation_time(times.get(i).copied().unwrap_or(0), speed);
                        (
                            r##"<g opacity="0">"##.to_string(),
                            format!(
                                r##"<set attributeName="opacity" to="1" begin="{at:.2}s" fill="freeze"/></g>"##
                            ),
                        )
                    }
                    _ => (String::new(), String::new()),
                };
                let _ = writeln!(
                    s,
                    r##"{open}<circle cx="{x}" cy="{y}" r="{r}" fill="{colour}" fill-opacity="{opacity}" stroke="{colour}" stroke-width="2"/><text x="{x}" y="{ty}" font-size="12" text-anchor="middle" fill="{colour}">{label}{n}</text>{show}"##,
                    x = sx(goal.position[0]),
                    y = sy(goal.position[1]),
                    ty = sy(goal.position[1]) + 4.0,
                    r = self.goal_radius * scale,
                    n = i + 1
                );
            }
        }
        let duration = animation.map(|speed| {
            self.animation_time(self.path.len().saturating_sub(1) as u32, speed)
                .max(0.1)
        });
        if self.path.len() > 1 {
            s.push_str(r##"<polyline fill="none" stroke="#2463b0" stroke-width="1.6" stroke-linejoin="round" points=""##);
            for p in &self.path {
                let _ = write!(s, "{:.1},{:.1} ", sx(p[0]), sy(p[1]));
            }
            s.push('"');
            if let Some(duration) = duration {
                // The path draws itself: a dash as long as the path,
                // offset from all of it to none.
                let length: f32 = self
                    .path
                    .windows(2)
                    .map(|w| (sx(w[1][0]) - sx(w[0][0])).hypot(sy(w[1][1]) - sy(w[0][1])))
                    .sum::<f32>()
                    .max(1.0);
                let _ = write!(
                    s,
                    r##" stroke-dasharray="{length:.1}" stroke-dashoffset="{length:.1}"><animate attributeName="stroke-dashoffset" from="{length:.1}" to="0" dur="{duration:.2}s" fill="freeze"/></polyline>"##
                );
                s.push('\n');
            } else {
                s.push_str("/>\n");
            }
        }
        if let (Some(duration), true) = (duration, self.path.len() > 1) {
            // The robot, moving along the path.
            s.push_str(r##"<circle r="6" fill="#d62728"><animateMotion fill="freeze" dur=""##);
            let _ = write!(s, "{duration:.2}s\" path=\"M");
            for p in &self.path {
                let _ = write!(s, " {:.1},{:.1}", sx(p[0]), sy(p[1]));
            }
            s.push_str("\"/></circle>\n");
        }
        if let (Some(first), Some(last)) = (self.path.first(), self.path.last()) {
            let _ = writeln!(
                s,
                r##"<circle cx="{}" cy="{}" r="5" fill="#fff" stroke="#2463b0" stroke-width="2"/>"##,
                sx(first[0]),
                sy(first[1])
            );
            let (dx, dy) = (
                self.final_heading.cos() * 0.25,
                self.final_heading.sin() * 0.25,
            );
            let _ = writeln!(
                s,
                r##"<circle cx="{x}" cy="{y}" r="5" fill="#2463b0"/><line x1="{x}" y1="{y}" x2="{}" y2="{}" stroke="#2463b0" stroke-width="2"/>"##,
                sx(last[0] + dx),
                sy(last[1] + dy),
                x = sx(last[0]),
                y = sy(last[1])
            );
        }
        let _ = writeln!(
            s,
            r##"<text x="10" y="{}" font-size="15">{}</text>"##,
            SIZE + 22.0,
            xml_escape(&self.caption)
        );
        let _ = writeln!(
            s,
            r##"<text x="10" y="{}" font-size="13"><tspan fill="#2e9d43">● nominal goals reached: {}</tspan>   <tspan fill="#f08a00">● adversarial goals reached: {}</tspan>   <tspan fill="#2463b0">— path, ○ start, ● end</tspan></text>"##,
            SIZE + 44.0,
            self.nominal_reached(),
            self.adversarial_reached()
        );
        s.push_str("</svg>\n");
        s
    }
}

fn update_goals(goals: &mut Vec<GoalVisit>, current: [f32; 2], step: u32, reached: bool) {
    if let Some(last) = goals.last_mut() {
        if reached && last.reached_at.is_none() {
            last.reached_at = Some(step);
        }
        if last.position != current {
            goals.push(GoalVisit {
                position: current,
                reached_at: None,
            });
        }
    }
}

fn xml_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
