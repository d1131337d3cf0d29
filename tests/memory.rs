//! Memory a burst of work took is given back: a policy server answering
//! 32 concurrent maximum batches, three times, returns to within a third
//! of the way from its resting size to its peak within seconds of the
//! burst ending (glibc keeps freed memory in its arenas unless told to
//! trim; every server process tells it, `nudge_service::memory`: the
//! learner's pushes and the watchers' buffers alike). Without the trim it
//! kept 334 of a 439 MB peak. A real process; sizes from /proc.

use std::time::{Duration, Instant};

mod common;
use common::{runtime, save_checkpoint, start_service, temp_dir};
use nudge_proto::v1::ActRequest;
use nudge_proto::v1::policy_service_client::PolicyServiceClient;

/// The resident size of process `pid`, in MB.
fn resident_mb(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

#[test]
fn a_policy_server_gives_back_what_a_burst_of_large_batches_took() {
    if !std::path::Path::new("/proc/self/status").exists() {
        eprintln!("skipped: no /proc here");
        return;
    }
    let dir = temp_dir("memory-act");
    let checkpoint = dir.join("victim.safetensors");
    save_checkpoint(
        &checkpoint,
        "nominal",
        nudge_policy::Architecture::nominal(28, 2),
    );
    let server = start_service(&[
        "policy-server",
        "--checkpoint",
        checkpoint.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
    ]);
    let pid = server.process.0.id();
    let resting = resident_mb(pid);
    let rows = 65_536u32;
    let peak = runtime().block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(server.url.clone())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let request = ActRequest {
            batch: rows,
            observations: vec![0.25; rows as usize * 28],
            deterministic: false,
            seed: 1,
        };
        let mut peak: f64 = 0.0;
        for _ in 0..3 {
            let calls: Vec<_> = (0..32)
                .map(|_| {
                    let mut client = PolicyServiceClient::new(channel.clone())
                        .max_decoding_message_size(64 << 20)
                        .max_encoding_message_size(64 << 20);
                    let request = request.clone();
                    tokio::spawn(async move { client.act(request).await.map(drop) })
                })
                .collect();
            let sampler = tokio::spawn(async move {
                let mut top: f64 = 0.0;
                for _ in 0..40 {
                    top = top.max(resident_mb(pid));
                    tokio::time::sleep(Duration::from_millis(25)).await;
                }
                top
            });
            for call in calls {
                call.await.unwrap().expect("a maximum batch is answered");
            }
            peak = peak.max(sampler.await.unwrap());
        }
        peak
    });
    // After the burst: back near the resting size within a few seconds.
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut now = resident_mb(pid);
    while now > resting + (peak - resting) / 3.0 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(250));
        now = resident_mb(pid);
    }
    eprintln!("policy server: resting {resting:.0} MB, peak {peak:.0} MB, after {now:.0} MB");
    assert!(
        peak > resting + 50.0,
        "the burst took no memory: {resting:.0} → {peak:.0} MB"
    );
    assert!(
        now <= resting + (peak - resting) / 3.0,
        "kept {now:.0} MB after the burst (resting {resting:.0}, peak {peak:.0})"
    );
    drop(server);
    std::fs::remove_dir_all(&dir).ok();
}
