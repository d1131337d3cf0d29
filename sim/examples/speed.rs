use nudge_sim::*;
use std::time::Instant;
fn main() {
    for robot in Robot::ALL {
        let mut body = RobotBody::new(RobotParams::calibrated(robot), &Arena::default());
        let n = 100_000;
        let t = Instant::now();
        for i in 0..n {
            body.step([((i as f32) * 0.01).sin(), 0.3]);
        }
        println!(
            "{robot} body: {:.2} us/step",
            t.elapsed().as_secs_f64() / n as f64 * 1e6
        );
        let t = Instant::now();
        for _ in 0..1000 {
            let _ = RobotBody::new(RobotParams::calibrated(robot), &Arena::default());
        }
        println!(
            "{robot} new: {:.2} us",
            t.elapsed().as_secs_f64() / 1000.0 * 1e6
        );
    }
}
