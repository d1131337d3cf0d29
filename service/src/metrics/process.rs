//! The process's own series, as Prometheus's client libraries name them
//! (`process_cpu_seconds_total`, `process_resident_memory_bytes`, ...), and
//! `nudge_build_info`: read from `/proc/self` at each scrape (Linux; on
//! another system they stay at zero), so a dashboard sees every role's CPU,
//! memory and descriptors beside its own series.

use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::registry::Registry;

/// Clock ticks per second of `/proc`'s CPU times (`USER_HZ`: 100 on every
/// Linux architecture nudge builds for).
const TICKS_PER_SECOND: f64 = 100.0;

/// The process series' handles.
#[derive(Clone, Debug, Default)]
pub struct ProcessMetrics {
    cpu_seconds: Counter<f64, std::sync::atomic::AtomicU64>,
    resident_bytes: Gauge,
    virtual_bytes: Gauge,
    open_fds: Gauge,
    max_fds: Gauge,
    threads: Gauge,
    start_time_seconds: Gauge,
    build_info: Family<[(&'static str, &'static str); 1], Gauge>,
}

impl ProcessMetrics {
    /// Registers every series in `registry` (unlabelled: one process).
    pub fn register(&self, registry: &mut Registry) {
        registry.register(
            "process_cpu_seconds",
            "Total user and system CPU time spent in seconds",
            self.cpu_seconds.clone(),
        );
        registry.register(
            "process_resident_memory_bytes",
            "Resident memory size in bytes",
            self.resident_bytes.clone(),
        );
        registry.register(
            "process_virtual_memory_bytes",
            "Virtual memory size in bytes",
            self.virtual_bytes.clone(),
        );
        registry.register(
            "process_open_fds",
            "Number of open file descriptors",
            self.open_fds.clone(),
        );
        registry.register(
            "process_max_fds",
            "Maximum number of open file descriptors (the soft limit)",
            self.max_fds.clone(),
        );
        registry.register(
            "process_threads",
            "Number of OS threads",
            self.threads.clone(),
        );
        registry.register(
            "process_start_time_seconds",
            "Start time of the process since the Unix epoch in seconds",
            self.start_time_seconds.clone(),
        );
        let _ = self
            .build_info
            .get_or_create(&[("version", env!("CARGO_PKG_VERSION"))])
            .set(1);
        registry.register(
            "nudge_build_info",
            "1, labelled with the version of nudge this process runs",
            self.build_info.clone(),
        );
    }

    /// Reads `/proc/self` into the series (what cannot be read is left).
    pub fn refresh(&self) {
        let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
        // The fields after the command name, which is in parentheses and
        // may hold spaces: field 3 (state) is the first of them.
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .map(|(_, rest)| rest.split_whitespace().collect())
            .unwrap_or_default();
        let field = |n: usize| fields.get(n - 3).and_then(|v| v.parse::<f64>().ok());
        if let (Some(user), Some(system)) = (field(14), field(15)) {
            let total = (user + system) / TICKS_PER_SECOND;
            let grew = total - self.cpu_seconds.get();
            if grew > 0.0 {
                self.cpu_seconds.inc_by(grew);
            }
        }
        if let Some(threads) = field(20) {
            self.threads.set(threads as i64);
        }
        if let (Some(start_ticks), Some(boot)) = (field(22), boot_time()) {
            self.start_time_seconds
                .set((boot + start_ticks / TICKS_PER_SECOND) as i64);
        }
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let kilobytes = |key: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.split_whitespace().next()?.parse::<i64>().ok())
        };
        if let Some(kb) = kilobytes("VmRSS:") {
            self.resident_bytes.set(kb * 1024);
        }
        if let Some(kb) = kilobytes("VmSize:") {
            self.virtual_bytes.set(kb * 1024);
        }
        if let Ok(entries) = std::fs::read_dir("/proc/self/fd") {
            // The listing's own descriptor is among them.
            self.open_fds.set(entries.count().saturating_sub(1) as i64);
        }
        let limits = std::fs::read_to_string("/proc/self/limits").unwrap_or_default();
        if let Some(soft) = limits
            .lines()
            .find_map(|l| l.strip_prefix("Max open files"))
            .and_then(|v| v.split_whitespace().next()?.parse::<i64>().ok())
        {
            self.max_fds.set(soft);
        }
    }
}

/// When the machine booted, in seconds since the Unix epoch.
fn boot_time() -> Option<f64> {
    std::fs::read_to_string("/proc/stat")
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("btime "))?
        .trim()
        .parse()
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_this_process() {
        let metrics = ProcessMetrics::default();
        let mut registry = Registry::default();
        metrics.register(&mut registry);
        metrics.refresh();
        if std::path::Path::new("/proc/self/stat").exists() {
            assert!(metrics.resident_bytes.get() > 0);
            assert!(metrics.open_fds.get() > 0);
            assert!(metrics.max_fds.get() >= metrics.open_fds.get());
            assert!(metrics.threads.get() >= 1);
            assert!(metrics.start_time_seconds.get() > 1_600_000_000);
        }
        let mut text = String::new();
        prometheus_client::encoding::text::encode(&mut text, &registry).unwrap();
        assert!(text.contains("process_cpu_seconds_total"), "{text}");
        assert!(text.contains("nudge_build_info{version=\""), "{text}");
    }
}
