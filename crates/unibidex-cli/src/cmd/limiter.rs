//! The last-line command limiter around the session's follower, and its report.

use unibidex_hal::{BimanualFollower, CommandLimiter, LimiterCounts, LimiterReport};
use unibidex_pipeline::Pipeline;

/// Wraps `follower` in a [`CommandLimiter`] with the limits of the pipeline's follower model
/// (joint ranges and velocity limits of the model, the configured acceleration limit) and returns
/// it with the limiter's counters.
pub fn wrap(
    follower: Box<dyn BimanualFollower>,
    pipeline: &Pipeline,
) -> anyhow::Result<(Box<dyn BimanualFollower>, LimiterCounts)> {
    let limits = unibidex_runtime::tick::follower_limits(pipeline)?;
    let limited = CommandLimiter::new(follower, limits);
    let counts = limited.counts();
    Ok((Box::new(limited), counts))
}

/// Prints the limiter's line of the summary.
pub fn print_report(r: &LimiterReport) {
    let arm = |c: &unibidex_hal::InterventionCounts| {
        format!(
            "{} held (non-finite {}, position {}, velocity {}, acceleration {}, step {})",
            c.held, c.non_finite, c.position, c.velocity, c.acceleration, c.step
        )
    };
    println!(
        "command limiter        {} commands · left {} · right {}",
        r.checked,
        arm(&r.arms.left),
        arm(&r.arms.right)
    );
}
