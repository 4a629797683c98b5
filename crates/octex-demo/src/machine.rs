//! What the demo ran on, so that its figures are read as relative to that machine.

use serde::Serialize;

/// The machine a report was measured on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Machine {
    /// Logical cores available to this process.
    pub cores: usize,
    /// The CPU's model name (`/proc/cpuinfo` on Linux; the architecture elsewhere).
    pub cpu: String,
    /// Operating system and architecture.
    pub os: String,
    /// One-minute load average when the demo started (Linux), or a negative number when
    /// unknown: a busy machine slows every figure.
    pub load_average: f64,
}

impl Machine {
    /// Describes the machine this process runs on.
    pub fn current() -> Machine {
        let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        let load_average = std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
            .unwrap_or(-1.0);
        Machine { cores, cpu, os: format!("{} {}", std::env::consts::OS, std::env::consts::ARCH), load_average }
    }
}
