//! `nudge bench act`: the policy server's `Act` latency (sequential calls)
//! and throughput (concurrent clients) over loopback, plaintext and
//! secured.

use crate::output::outln;

use std::time::{Duration, Instant};

use nudge_service::embedded::Loopback;
use nudge_service::metrics::Telemetry;
use nudge_service::policy_server::{PolicyServer, ServedPolicy};

use super::{bench_configurations, fresh_victim, quantile};
use crate::commands::CommandResult;

/// Sequential `Act` latencies (s) and the concurrent clients' calls/s
/// against an in-process policy server secured as `loopback` says.
async fn act_on_loopback(
    policy: ServedPolicy,
    loopback: &Loopback,
    batch: u32,
    calls: u32,
    clients: u32,
) -> anyhow::Result<(Vec<f64>, f64)> {
    use nudge_proto::v1::ActRequest;
    use nudge_proto::v1::policy_service_client::PolicyServiceClient;
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let (listener, addr) = nudge_service::bind("127.0.0.1:0").await?;
    let telemetry = Telemetry::new();
    let server = tokio::spawn(nudge_service::serve(
        listener,
        PolicyServer::new(policy, &telemetry).into_service(),
        "policy server",
        loopback.server.clone(),
        nudge_service::connections::ConnectionLimits::default(),
        telemetry.connections("policy server"),
        stop_rx,
    ));
    let scheme = if loopback.client.tls() {
        "https"
    } else {
        "http"
    };
    let url = format!("{scheme}://{addr}");
    let request = ActRequest {
        batch,
        observations: vec![0.3; batch as usize * 28],
        deterministic: false,
        seed: 1,
    };
    let connect = || async {
        loopback
            .client
            .connect(&url, Duration::from_secs(5))
            .await
            .map(PolicyServiceClient::new)
    };
    let mut client = connect().await?;
    for _ in 0..50 {
        client
            .act(request.clone())
            .await
            .map_err(|e| anyhow::Error::msg(e.to_string()))?;
    }
    let mut latencies = Vec::with_capacity(calls as usize);
    for _ in 0..calls {
        let t = Instant::now();
        client
            .act(request.clone())
            .await
            .map_err(|e| anyhow::Error::msg(e.to_string()))?;
        latencies.push(t.elapsed().as_secs_f64());
    }
    let t = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let mut c = connect().await?;
        let r = request.clone();
        tasks.push(tokio::spawn(async move {
            for _ in 0..calls {
                c.act(r.clone())
                    .await
                    .map_err(|e| anyhow::Error::msg(e.to_string()))?;
            }
            Ok::<(), anyhow::Error>(())
        }));
    }
    for task in tasks {
        task.await
            .map_err(|e| anyhow::Error::msg(e.to_string()))??;
    }
    let throughput = (clients * calls) as f64 / t.elapsed().as_secs_f64();
    let _ = stop_tx.send(true);
    let _ = server.await;
    Ok((latencies, throughput))
}

/// `nudge bench act`: `Act` latency (sequential calls) and throughput
/// (concurrent clients) of a policy server on loopback (plaintext, and
/// with `--tls`/`--token` the secured path beside it).
pub fn act(args: crate::cli::BenchActArgs) -> CommandResult {
    let dir = std::env::temp_dir().join(format!("nudge-bench-act-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::Error::msg(format!("cannot create {}: {e}", dir.display())))?;
    let victim = fresh_victim(&dir)?;
    let victim_bytes = std::fs::read(&victim).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let configurations = bench_configurations(args.secured, &dir)?;
    let (batch, calls, clients) = (args.batch, args.calls, args.clients);
    let runtime = crate::commands::train::runtime()?;
    let mut results = Vec::new();
    for (name, loopback) in &configurations {
        let policy = ServedPolicy::from_bytes(&victim_bytes, "bench victim")?;
        let (latencies, throughput) =
            runtime.block_on(act_on_loopback(policy, loopback, batch, calls, clients))?;
        results.push((name.clone(), latencies, throughput));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let loaded = if args.load_clients > 0 {
        Some(act_under_load(&victim_bytes, &args)?)
    } else {
        None
    };
    if let Some(l) = &loaded
        && !args.json
    {
        outln!(
            "Act, batch {batch}, separate server process, {} clients sending batches of {} back to back: p50 {:.0} µs, p99 {:.0} µs",
            args.load_clients,
            args.load_batch,
            quantile(l, 0.5) * 1e6,
            quantile(l, 0.99) * 1e6
        );
    }
    let us = |l: &[f64], q: f64| quantile(l, q) * 1e6;
    if !args.json {
        for (name, latencies, throughput) in &results {
            outln!(
                "Act, batch {batch} ({name}): p50 {:.0} µs, p99 {:.0} µs (sequential); {throughput:.0} calls/s = {:.0} rows/s with {clients} concurrent clients",
                us(latencies, 0.5),
                us(latencies, 0.99),
                throughput * batch as f64
            );
        }
        if let [(_, plain, _), .., (name, secured, _)] = &results[..]
            && results.len() > 1
        {
            outln!(
                "{name}: p50 {:+.0} µs against plaintext",
                us(secured, 0.5) - us(plain, 0.5)
            );
        }
    }
    let (_, latencies, throughput) = &results[0];
    let by_configuration: serde_json::Map<String, serde_json::Value> = results
        .iter()
        .map(|(name, l, t)| {
            (
                name.clone(),
                serde_json::json!({
                    "p50_us": us(l, 0.5), "p99_us": us(l, 0.99), "calls_per_s": t,
                }),
            )
        })
        .collect();
    let report = serde_json::json!({
        "bench": "act",
        "batch": batch,
        "calls": calls,
        "p50_us": us(latencies, 0.5),
        "p99_us": us(latencies, 0.99),
        "clients": clients,
        "calls_per_s": throughput,
        "rows_per_s": throughput * batch as f64,
        "load_clients": args.load_clients,
        "load_batch": args.load_batch,
        "loaded_p50_us": loaded.as_ref().map(|l| quantile(l, 0.5) * 1e6),
        "loaded_p99_us": loaded.as_ref().map(|l| quantile(l, 0.99) * 1e6),
        "configurations": by_configuration,
        "secured_p50_extra_us": (results.len() > 1).then(|| us(&results[results.len() - 1].1, 0.5) - us(latencies, 0.5)),
    });
    outln!("{report}");
    Ok(())
}

/// Latencies (s) of `calls` sequential calls of `batch` rows to a policy
/// server in its own process while `load_clients` clients send
/// `load_batch` rows each, back to back.
fn act_under_load(checkpoint: &[u8], args: &crate::cli::BenchActArgs) -> anyhow::Result<Vec<f64>> {
    use nudge_proto::v1::ActRequest;
    use nudge_proto::v1::policy_service_client::PolicyServiceClient;
    use std::io::BufRead as _;
    let dir = std::env::temp_dir().join(format!("nudge-bench-load-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let file = dir.join("victim.safetensors");
    std::fs::write(&file, checkpoint).map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let exe = std::env::current_exe().map_err(|e| anyhow::Error::msg(e.to_string()))?;
    let mut child = std::process::Command::new(exe)
        .args(["policy-server", "--listen", "127.0.0.1:0", "--checkpoint"])
        .arg(&file)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| anyhow::Error::msg(format!("cannot start a policy server: {e}")))?;
    let mut line = String::new();
    if let Some(out) = child.stdout.take() {
        let _ = std::io::BufReader::new(out).read_line(&mut line);
    }
    let url = format!("http://{}", line.trim().rsplit(' ').next().unwrap_or(""));
    let request = |batch: u32| ActRequest {
        batch,
        observations: vec![0.3; batch as usize * 28],
        deterministic: false,
        seed: 1,
    };
    let (calls, load_clients, load_batch, batch) =
        (args.calls, args.load_clients, args.load_batch, args.batch);
    let result = crate::commands::train::runtime()?.block_on(async move {
        let connect = |url: String| async move {
            for _ in 0..100 {
                if let Ok(c) = PolicyServiceClient::connect(url.clone()).await {
                    return Ok(c
                        .max_encoding_message_size(64 << 20)
                        .max_decoding_message_size(64 << 20));
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(anyhow::Error::msg(format!(
                "cannot reach the policy server at {url}"
            )))
        };
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let mut load = Vec::new();
        for _ in 0..load_clients {
            let mut c = connect(url.clone()).await?;
            let r = request(load_batch);
            let stop = stop_rx.clone();
            load.push(tokio::spawn(async move {
                while !*stop.borrow() {
                    let _ = c.act(r.clone()).await;
                }
            }));
        }
        let mut client = connect(url.clone()).await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let r = request(batch);
        let mut latencies = Vec::with_capacity(calls as usize);
        for _ in 0..calls {
            let t = Instant::now();
            client
                .act(r.clone())
                .await
                .map_err(|e| anyhow::Error::msg(e.to_string()))?;
            latencies.push(t.elapsed().as_secs_f64());
        }
        let _ = stop_tx.send(true);
        for task in load {
            task.abort();
        }
        Ok::<_, anyhow::Error>(latencies)
    });
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&dir);
    result
}
