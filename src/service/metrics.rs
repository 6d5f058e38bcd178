//! Prometheus metrics in the text exposition format, written by hand: request counts and
//! latency, plans and expanded nodes, open sessions, command latency.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use crate::plan::{Plan, PlanError};

/// Upper bounds of the latency histograms, seconds.
const BUCKETS_S: [f64; 14] =
    [0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0];

/// A cumulative latency histogram.
#[derive(Debug, Default)]
struct Histogram {
    counts: [u64; BUCKETS_S.len()],
    count: u64,
    sum_s: f64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (i, bound) in BUCKETS_S.iter().enumerate() {
            if seconds <= *bound {
                self.counts[i] += 1;
            }
        }
        self.count += 1;
        self.sum_s += seconds;
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (bound, count) in BUCKETS_S.iter().zip(self.counts) {
            let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"{bound}\"}} {count}");
        }
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {}", self.count);
        let braces = if labels.is_empty() { String::new() } else { format!("{{{labels}}}") };
        let _ = writeln!(out, "{name}_sum{braces} {}", self.sum_s);
        let _ = writeln!(out, "{name}_count{braces} {}", self.count);
    }
}

/// The service's counters.
#[derive(Debug, Default)]
pub struct Metrics {
    requests: Mutex<BTreeMap<(String, String, u16), u64>>,
    request_latency: Mutex<BTreeMap<(String, String), Histogram>>,
    plans: Mutex<BTreeMap<&'static str, u64>>,
    plan_latency: Mutex<Histogram>,
    expanded_nodes: AtomicU64,
    command_latency: Mutex<Histogram>,
    commands: AtomicU64,
    sessions_started: AtomicU64,
    shed: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Metrics {
    /// Counts one answered request.
    pub fn record_request(&self, method: &str, route: &str, status: u16, latency: Duration) {
        *lock(&self.requests).entry((method.to_owned(), route.to_owned(), status)).or_default() += 1;
        lock(&self.request_latency)
            .entry((method.to_owned(), route.to_owned()))
            .or_default()
            .observe(latency.as_secs_f64());
    }

    /// Counts one plan and its expanded nodes.
    pub fn record_plan(&self, result: &Result<Plan, PlanError>, latency: Duration) {
        let outcome = match result {
            Ok(plan) => {
                self.expanded_nodes.fetch_add(plan.search.expanded as u64, Ordering::Relaxed);
                "found"
            }
            Err(error) => crate::wire::ErrorCode::from(error).as_str(),
        };
        *lock(&self.plans).entry(outcome).or_default() += 1;
        lock(&self.plan_latency).observe(latency.as_secs_f64());
    }

    /// Counts one WebSocket command and the time from its update's arrival to its send.
    pub fn record_command(&self, latency: Duration) {
        self.commands.fetch_add(1, Ordering::Relaxed);
        lock(&self.command_latency).observe(latency.as_secs_f64());
    }

    /// Counts one started session.
    pub fn record_session_started(&self) {
        self.sessions_started.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts one request shed by the concurrency limit.
    pub fn record_shed(&self) {
        self.shed.fetch_add(1, Ordering::Relaxed);
    }

    /// The text exposition, with the current number of open sessions.
    pub fn render(&self, open_sessions: usize) -> String {
        let mut out = String::new();
        out.push_str("# HELP fusion_nav_http_requests_total HTTP requests answered.\n");
        out.push_str("# TYPE fusion_nav_http_requests_total counter\n");
        for ((method, route, status), n) in lock(&self.requests).iter() {
            let _ = writeln!(
                out,
                "fusion_nav_http_requests_total{{method=\"{method}\",route=\"{route}\",status=\"{status}\"}} {n}"
            );
        }
        out.push_str("# HELP fusion_nav_http_request_duration_seconds HTTP request latency.\n");
        out.push_str("# TYPE fusion_nav_http_request_duration_seconds histogram\n");
        for ((method, route), h) in lock(&self.request_latency).iter() {
            h.render(
                &mut out,
                "fusion_nav_http_request_duration_seconds",
                &format!("method=\"{method}\",route=\"{route}\""),
            );
        }
        single(
            &mut out,
            "fusion_nav_http_requests_shed_total",
            "Requests refused with 503 by the concurrency limit.",
            "counter",
            self.shed.load(Ordering::Relaxed),
        );
        out.push_str("# HELP fusion_nav_plans_total Global plans by outcome.\n");
        out.push_str("# TYPE fusion_nav_plans_total counter\n");
        for (outcome, n) in lock(&self.plans).iter() {
            let _ = writeln!(out, "fusion_nav_plans_total{{outcome=\"{outcome}\"}} {n}");
        }
        out.push_str("# HELP fusion_nav_plan_duration_seconds Global plan latency.\n");
        out.push_str("# TYPE fusion_nav_plan_duration_seconds histogram\n");
        lock(&self.plan_latency).render(&mut out, "fusion_nav_plan_duration_seconds", "");
        single(
            &mut out,
            "fusion_nav_plan_expanded_nodes_total",
            "Nodes expanded by found plans.",
            "counter",
            self.expanded_nodes.load(Ordering::Relaxed),
        );
        single(&mut out, "fusion_nav_sessions_open", "Robot sessions open now.", "gauge", open_sessions);
        single(
            &mut out,
            "fusion_nav_sessions_started_total",
            "Robot sessions started.",
            "counter",
            self.sessions_started.load(Ordering::Relaxed),
        );
        single(
            &mut out,
            "fusion_nav_commands_total",
            "Velocity commands sent.",
            "counter",
            self.commands.load(Ordering::Relaxed),
        );
        out.push_str(
            "# HELP fusion_nav_command_duration_seconds Time from an update's arrival to its command.\n",
        );
        out.push_str("# TYPE fusion_nav_command_duration_seconds histogram\n");
        lock(&self.command_latency).render(&mut out, "fusion_nav_command_duration_seconds", "");
        out
    }
}

/// One metric with a single value: its HELP and TYPE lines and the sample.
fn single(out: &mut String, name: &str, help: &str, kind: &str, value: impl std::fmt::Display) {
    let _ = writeln!(out, "# HELP {name} {help}");
    let _ = writeln!(out, "# TYPE {name} {kind}");
    let _ = writeln!(out, "{name} {value}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_are_cumulative() {
        let mut h = Histogram::default();
        h.observe(0.003);
        h.observe(0.2);
        let mut out = String::new();
        h.render(&mut out, "x", "");
        assert!(out.contains("x_bucket{le=\"0.005\"} 1"), "{out}");
        assert!(out.contains("x_bucket{le=\"0.25\"} 2"), "{out}");
        assert!(out.contains("x_count 2"), "{out}");
    }
}
