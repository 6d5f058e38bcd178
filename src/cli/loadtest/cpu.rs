//! CPU time of a process, read from Linux's `/proc/<pid>/stat` (user plus system time of
//! all its threads, in clock ticks of `sysconf(_SC_CLK_TCK)`, usually 10 ms). The load test
//! reads the server's (`--server-pid`) and its own before and after the measured run.

use std::time::Duration;

/// The CPU time process `pid` has used so far; an error naming the file when it cannot
/// be read (no such process, not Linux).
pub fn process_cpu(pid: u32) -> Result<Duration, String> {
    let path = format!("/proc/{pid}/stat");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {path}: {e}"))?;
    parse_stat(&text).ok_or_else(|| format!("cannot parse {path}"))
}

/// User plus system time from the text of a `stat` file. The command name (field 2) is
/// in parentheses and may hold spaces, so the fields are counted after its last `)`:
/// utime and stime are fields 14 and 15 of the file.
fn parse_stat(text: &str) -> Option<Duration> {
    let after_name = &text[text.rfind(')')? + 1..];
    let mut fields = after_name.split_whitespace().skip(11);
    let utime: u64 = fields.next()?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some(ticks_to_duration(utime + stime))
}

fn ticks_to_duration(ticks: u64) -> Duration {
    // SAFETY: sysconf takes a constant name and touches no memory of ours.
    let per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let per_s = if per_s > 0 { per_s as u64 } else { 100 };
    Duration::from_nanos(ticks.saturating_mul(1_000_000_000) / per_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_utime_and_stime_after_the_command_name() {
        // Fields 14 and 15 are 30 and 12 ticks; the name holds a space and a parenthesis.
        let stat = "4242 (fusion (nav) x) S 1 2 3 4 5 6 7 8 9 10 30 12 0 0 20 0 9 0 100 0 0";
        let ticks = ticks_to_duration(42);
        assert_eq!(parse_stat(stat), Some(ticks));
        assert_eq!(parse_stat("garbage"), None);
        assert!(process_cpu(std::process::id()).is_ok());
        assert!(process_cpu(u32::MAX).unwrap_err().contains("/proc/4294967295/stat"));
    }
}
