//! An episode as an animated GIF: the trace's frames drawn by
//! [`super::raster`], every `stride`-th step, played at the robot's own
//! pace times `speed`.
//!
//! Frames share one fixed palette (the raster's colours, their blends
//! toward the background and white for anti-aliased edges, and a grey
//! ramp), so no frame is quantised on its own; each frame after the first
//! holds only the rectangle of pixels that changed (kept under the next),
//! which keeps a 1000-step episode to a few hundred kilobytes.

use std::collections::HashMap;

use super::EpisodeTrace;
use super::raster::{PALETTE, draw_frame, frame_height};

/// How an animation is cut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnimationOptions {
    /// Pixel width (the height follows).
    pub width: u32,
    /// Draw every `stride`-th step.
    pub stride: usize,
    /// Playback speed relative to the robot's own time.
    pub speed: f32,
}

impl Default for AnimationOptions {
    /// 360 pixels, every 4th step, real time.
    fn default() -> Self {
        AnimationOptions {
            width: 360,
            stride: 4,
            speed: 1.0,
        }
    }
}

/// The fixed palette: 256 RGB entries.
fn palette() -> Vec<[u8; 3]> {
    let mut colours: Vec<[u8; 3]> = Vec::with_capacity(256);
    let mut push = |c: [u8; 3]| {
        if !colours.contains(&c) && colours.len() < 256 {
            colours.push(c);
        }
    };
    let blend = |a: [u8; 3], b: [u8; 3], t: f32| -> [u8; 3] {
        std::array::from_fn(|k| (a[k] as f32 * (1.0 - t) + b[k] as f32 * t).round() as u8)
    };
    for c in PALETTE {
        push(c);
    }
    for c in PALETTE {
        for toward in [PALETTE[0], [255, 255, 255]] {
            for step in 1..8 {
                push(blend(c, toward, step as f32 / 8.0));
            }
        }
    }
    for g in 0..32 {
        let v = (g * 255 / 31) as u8;
        push([v, v, v]);
    }
    while colours.len() < 256 {
        colours.push([0, 0, 0]);
    }
    colours
}

/// Maps RGB pixels to the nearest palette entry (remembering each colour
/// once seen: a frame holds few distinct colours).
struct Quantiser {
    palette: Vec<[u8; 3]>,
    seen: HashMap<[u8; 3], u8>,
}

impl Quantiser {
    fn new() -> Self {
        Quantiser {
            palette: palette(),
            seen: HashMap::new(),
        }
    }

    fn index(&mut self, c: [u8; 3]) -> u8 {
        if let Some(&i) = self.seen.get(&c) {
            return i;
        }
        let distance =
            |p: &[u8; 3]| -> i32 { (0..3).map(|k| (p[k] as i32 - c[k] as i32).pow(2)).sum() };
        let best = self
            .palette
            .iter()
            .enumerate()
            .min_by_key(|(_, p)| distance(p))
            .map_or(0, |(i, _)| i as u8);
        self.seen.insert(c, best);
        best
    }
}

/// The trace as an animated GIF (looping). An empty trace is an error.
pub fn to_gif(trace: &EpisodeTrace, options: AnimationOptions) -> Result<Vec<u8>, String> {
    if trace.frames.is_empty() {
        return Err("the episode has no frames".into());
    }
    if !(16..=4096).contains(&options.width) {
        return Err(format!(
            "width must be 16 to 4096 pixels, got {}",
            options.width
        ));
    }
    if options.stride == 0 {
        return Err("stride must be at least 1".into());
    }
    if !(options.speed.is_finite() && options.speed > 0.0) {
        return Err(format!("speed must be positive, got {}", options.speed));
    }
    let (w, h) = (options.width, frame_height(options.width));
    let mut quantiser = Quantiser::new();
    let flat: Vec<u8> = quantiser.palette.iter().flatten().copied().collect();
    let mut out = Vec::new();
    {
        let mut encoder =
            gif::Encoder::new(&mut out, w as u16, h as u16, &flat).map_err(|e| e.to_string())?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| e.to_string())?;
        let seconds = trace.robot.step_seconds() * options.stride as f32 / options.speed;
        let delay = (seconds * 100.0).round().clamp(2.0, 65_535.0) as u16;
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        let mut previous: Option<Vec<u8>> = None;
        let mut indexes: Vec<usize> = (0..trace.frames.len()).step_by(options.stride).collect();
        if indexes.last() != Some(&(trace.frames.len() - 1)) {
            indexes.push(trace.frames.len() - 1);
        }
        for (k, &i) in indexes.iter().enumerate() {
            draw_frame(trace, i, w, &mut rgb);
            let pixels: Vec<u8> = rgb
                .chunks_exact(3)
                .map(|p| quantiser.index([p[0], p[1], p[2]]))
                .collect();
            // The last frame lingers a second before the loop starts over.
            let frame_delay = if k + 1 == indexes.len() {
                delay.max(100)
            } else {
                delay
            };
            let frame = match &previous {
                None => full_frame(&pixels, w, h, frame_delay),
                Some(before) => changed_frame(before, &pixels, w, h, frame_delay),
            };
            encoder.write_frame(&frame).map_err(|e| e.to_string())?;
            previous = Some(pixels);
        }
    }
    Ok(out)
}

fn full_frame(pixels: &[u8], w: u32, h: u32, delay: u16) -> gif::Frame<'static> {
    gif::Frame {
        width: w as u16,
        height: h as u16,
        buffer: pixels.to_vec().into(),
        delay,
        dispose: gif::DisposalMethod::Keep,
        ..gif::Frame::default()
    }
}

/// Only the rectangle where `now` differs from `before` (one pixel when
/// nothing changed: GIF frames cannot be empty).
fn changed_frame(before: &[u8], now: &[u8], w: u32, h: u32, delay: u16) -> gif::Frame<'static> {
    let (w, h) = (w as usize, h as usize);
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0usize, 0usize);
    for y in 0..h {
        let row = y * w;
        for x in 0..w {
            if before[row + x] != now[row + x] {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if x0 > x1 {
        (x0, y0, x1, y1) = (0, 0, 0, 0);
    }
    let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut buffer = Vec::with_capacity(cw * ch);
    for y in y0..=y1 {
        buffer.extend_from_slice(&now[y * w + x0..y * w + x1 + 1]);
    }
    gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: cw as u16,
        height: ch as u16,
        buffer: buffer.into(),
        delay,
        dispose: gif::DisposalMethod::Keep,
        ..gif::Frame::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::raster::{frame_height, frame_rgb};
    use crate::{Env, EnvConfig, Robot, pursuit_action};

    fn pursuit_trace(steps: u32) -> EpisodeTrace {
        let mut env = Env::new(EnvConfig::new(Robot::Point), 4).unwrap();
        let mut trace = EpisodeTrace::start(&env, "test");
        let params = env.config().params;
        for step in 1..=steps {
            let a = pursuit_action(&params, env.state(), env.nominal_goal());
            let o = env.step(a).unwrap();
            trace.record_actions(
                &env,
                step,
                Some((a, a)),
                o.nominal_reached,
                o.adversarial_reached,
            );
        }
        trace
    }

    #[test]
    fn a_frame_shows_both_goals_in_their_colours() {
        let trace = pursuit_trace(10);
        let width = 300;
        let rgb = frame_rgb(&trace, 10, width);
        assert_eq!(rgb.len(), (width * frame_height(width) * 3) as usize);
        let frame = trace.frames[10];
        let half = trace.arena.placement_half_extent + trace.goal_radius + 0.1;
        let pixel = |p: [f32; 2]| {
            let scale = width as f32 / (2.0 * half);
            let (x, y) = (
                ((p[0] + half) * scale) as u32,
                ((half - p[1]) * scale) as u32,
            );
            let i = ((y * width + x) * 3) as usize;
            [rgb[i], rgb[i + 1], rgb[i + 2]]
        };
        let nominal = pixel(frame.nominal_goal);
        let adversarial = pixel(frame.adversarial_goal);
        assert!(
            nominal[1] > nominal[0] && nominal[1] > nominal[2],
            "nominal goal green: {nominal:?}"
        );
        assert!(
            adversarial[0] > adversarial[2],
            "adversarial goal orange: {adversarial:?}"
        );
    }

    #[test]
    fn the_gif_holds_every_strided_frame_and_decodes() {
        let trace = pursuit_trace(100);
        let options = AnimationOptions {
            width: 160,
            stride: 10,
            speed: 1.0,
        };
        let bytes = to_gif(&trace, options).unwrap();
        let mut decoder = gif::DecodeOptions::new().read_info(&bytes[..]).unwrap();
        assert_eq!(decoder.width(), 160);
        let mut frames = 0;
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert!(frame.width <= 160);
            frames += 1;
        }
        // Frames 0, 10, ..., 100 of 101.
        assert_eq!(frames, 11);
        assert!(
            to_gif(
                &trace,
                AnimationOptions {
                    stride: 0,
                    ..options
                }
            )
            .is_err()
        );
        assert!(
            to_gif(
                &trace,
                AnimationOptions {
                    speed: f32::NAN,
                    ..options
                }
            )
            .is_err()
        );
    }
}
