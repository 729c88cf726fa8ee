//! One request's attempts: retried after a 429, a 503 or a connection error with jittered
//! exponential backoff, or after exactly the server's `Retry-After`, within the retry
//! budget (`llm.max_retries`) and the question's deadline; each attempt is given what is
//! left of that deadline, capped at `llm.attempt_timeout_ms`. The HTTP attempt itself is
//! passed in, so the policy is tested here on a paused clock without a server.

use super::super::client::AttemptError;
use super::super::config::LlmConfig;
use super::LlmError;
use rand::{Rng, SeedableRng};
use std::future::Future;
use std::time::Duration;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// The result of one request: a completion's content or why there is none.
#[derive(Debug, PartialEq)]
pub(super) enum Outcome {
    Content(String),
    /// The error, and whether an attempt failed in a way that counts against the endpoint.
    Failed(LlmError, bool),
}

/// Backoff before retry `n` (from 0): the server's `Retry-After` when it gave one (capped
/// at `retry_max_ms`), otherwise a uniform draw from the upper half of an exponential
/// ceiling, `retry_base_ms · 2ⁿ` capped at `retry_max_ms`.
pub(super) fn backoff(cfg: &LlmConfig, n: u32, retry_after: Option<Duration>) -> Duration {
    if let Some(ra) = retry_after {
        return ra.min(Duration::from_millis(cfg.retry_max_ms.max(1)));
    }
    let ceiling_ms = cfg
        .retry_base_ms
        .saturating_mul(1u64 << n.min(16))
        .min(cfg.retry_max_ms)
        .max(1);
    // Jitter exists to spread clients apart, so it is seeded from the clock on purpose.
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ u64::from(n));
    Duration::from_millis(rng.gen_range(ceiling_ms / 2..=ceiling_ms))
}

/// Calls `attempt(timeout)` until it returns content, fails in a way not worth retrying,
/// the retry budget is spent, the next backoff would end at or past `deadline`, or
/// `shutdown` is cancelled. `on_retry` runs before each backoff sleep. A timed-out attempt
/// ends the request as [`LlmError::Deadline`]; other failures as [`LlmError::Endpoint`].
pub(super) async fn with_retries<A, F>(
    cfg: &LlmConfig,
    deadline: Instant,
    shutdown: &CancellationToken,
    mut attempt: A,
    mut on_retry: impl FnMut(),
) -> Outcome
where
    A: FnMut(Duration) -> F,
    F: Future<Output = Result<String, AttemptError>>,
{
    let mut retries = 0;
    loop {
        let now = Instant::now();
        let Some(remaining) = deadline
            .checked_duration_since(now)
            .filter(|d| !d.is_zero())
        else {
            return Outcome::Failed(LlmError::Deadline, false);
        };
        let timeout = remaining.min(Duration::from_millis(cfg.attempt_timeout_ms));
        let result = tokio::select! {
            r = attempt(timeout) => r,
            _ = shutdown.cancelled() => return Outcome::Failed(LlmError::ShuttingDown, false),
        };
        let e = match result {
            Ok(content) => return Outcome::Content(content),
            Err(e) => e,
        };
        let failed = e.is_endpoint_failure();
        if !e.retryable() || retries >= cfg.max_retries {
            return Outcome::Failed(
                if matches!(e, AttemptError::Timeout(_)) {
                    LlmError::Deadline
                } else {
                    LlmError::Endpoint(e.to_string())
                },
                failed,
            );
        }
        let wait = backoff(cfg, retries, e.retry_after());
        if Instant::now() + wait >= deadline {
            return Outcome::Failed(LlmError::Endpoint(e.to_string()), failed);
        }
        retries += 1;
        on_retry();
        tokio::select! {
            _ = tokio::time::sleep(wait) => {}
            _ = shutdown.cancelled() => return Outcome::Failed(LlmError::ShuttingDown, false),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;
    use std::sync::Mutex;

    /// A scripted endpoint: answers attempts from `replies` in order (content once they
    /// run out) and records when each attempt started and the timeout it was given.
    #[derive(Default)]
    struct Scripted {
        replies: Mutex<VecDeque<Result<String, AttemptError>>>,
        calls: Mutex<Vec<(Instant, Duration)>>,
    }

    impl Scripted {
        fn new(replies: Vec<Result<String, AttemptError>>) -> Self {
            Self {
                replies: Mutex::new(replies.into()),
                calls: Mutex::default(),
            }
        }

        fn attempt(&self, timeout: Duration) -> Result<String, AttemptError> {
            self.calls
                .lock()
                .expect("lock")
                .push((Instant::now(), timeout));
            self.replies
                .lock()
                .expect("lock")
                .pop_front()
                .unwrap_or_else(|| Ok("fine".to_string()))
        }

        fn calls(&self) -> Vec<(Instant, Duration)> {
            self.calls.lock().expect("lock").clone()
        }

        fn gaps(&self) -> Vec<Duration> {
            self.calls().windows(2).map(|w| w[1].0 - w[0].0).collect()
        }
    }

    fn status(status: u16, retry_after_s: Option<u64>) -> AttemptError {
        AttemptError::Status {
            status,
            retry_after: retry_after_s.map(Duration::from_secs),
            body: String::new(),
        }
    }

    fn cfg(max_retries: u32) -> LlmConfig {
        LlmConfig {
            max_retries,
            retry_base_ms: 100,
            retry_max_ms: 60_000,
            attempt_timeout_ms: 60_000,
            ..LlmConfig::default()
        }
    }

    async fn run(cfg: &LlmConfig, lifetime: Duration, endpoint: &Scripted) -> (Outcome, u32) {
        let mut retries = 0;
        let outcome = with_retries(
            cfg,
            Instant::now() + lifetime,
            &CancellationToken::new(),
            |timeout| {
                let r = endpoint.attempt(timeout);
                async move { r }
            },
            || retries += 1,
        )
        .await;
        (outcome, retries)
    }

    #[test]
    fn backoff_honours_retry_after_and_caps() {
        let cfg = LlmConfig::default();
        assert_eq!(
            backoff(&cfg, 0, Some(Duration::from_secs(2))),
            Duration::from_secs(2)
        );
        assert_eq!(
            backoff(&cfg, 0, Some(Duration::from_secs(600))),
            Duration::from_millis(cfg.retry_max_ms)
        );
        for n in 0..20 {
            let b = backoff(&cfg, n, None);
            assert!(b <= Duration::from_millis(cfg.retry_max_ms), "{b:?}");
            assert!(b >= Duration::from_millis(cfg.retry_base_ms / 2), "{b:?}");
        }
    }

    #[tokio::test(start_paused = true)]
    async fn the_retry_waits_exactly_the_servers_retry_after() {
        let endpoint = Scripted::new(vec![Err(status(429, Some(7)))]);
        let (outcome, retries) = run(&cfg(3), Duration::from_secs(60), &endpoint).await;
        assert_eq!(outcome, Outcome::Content("fine".into()));
        assert_eq!(retries, 1);
        assert_eq!(endpoint.gaps(), [Duration::from_secs(7)]);
    }

    #[tokio::test(start_paused = true)]
    async fn without_retry_after_the_backoff_doubles_within_its_jitter() {
        let endpoint = Scripted::new(vec![
            Err(status(503, None)),
            Err(AttemptError::Connect("refused".into())),
            Err(status(503, None)),
        ]);
        let (outcome, retries) = run(&cfg(3), Duration::from_secs(60), &endpoint).await;
        assert_eq!(outcome, Outcome::Content("fine".into()));
        assert_eq!(retries, 3);
        let gaps = endpoint.gaps();
        assert_eq!(gaps.len(), 3);
        for (n, gap) in gaps.into_iter().enumerate() {
            let ceiling = Duration::from_millis(100 << n);
            assert!(gap >= ceiling / 2 && gap <= ceiling, "retry {n}: {gap:?}");
        }
    }

    #[tokio::test(start_paused = true)]
    async fn a_wait_that_would_pass_the_deadline_ends_the_request_at_once() {
        let endpoint = Scripted::new(vec![Err(status(429, Some(30)))]);
        let started = Instant::now();
        let (outcome, retries) = run(&cfg(3), Duration::from_secs(10), &endpoint).await;
        assert!(
            matches!(&outcome, Outcome::Failed(LlmError::Endpoint(m), true) if m.contains("429")),
            "{outcome:?}"
        );
        assert_eq!((retries, endpoint.calls().len()), (0, 1));
        assert_eq!(Instant::now(), started, "nothing was waited for");
    }

    #[tokio::test(start_paused = true)]
    async fn the_budget_and_errors_not_worth_retrying_end_the_request() {
        let always = || (0..10).map(|_| Err(status(503, None))).collect();
        let endpoint = Scripted::new(always());
        let (outcome, retries) = run(&cfg(1), Duration::from_secs(60), &endpoint).await;
        assert!(matches!(
            outcome,
            Outcome::Failed(LlmError::Endpoint(_), true)
        ));
        assert_eq!((retries, endpoint.calls().len()), (1, 2));

        for (error, expected) in [
            (
                status(400, None),
                Outcome::Failed(LlmError::Endpoint(status(400, None).to_string()), false),
            ),
            (
                AttemptError::Timeout(Duration::from_secs(1)),
                Outcome::Failed(LlmError::Deadline, true),
            ),
            (
                AttemptError::Malformed("no choices".into()),
                Outcome::Failed(
                    LlmError::Endpoint(AttemptError::Malformed("no choices".into()).to_string()),
                    false,
                ),
            ),
        ] {
            let endpoint = Scripted::new(vec![Err(error)]);
            let (outcome, retries) = run(&cfg(3), Duration::from_secs(60), &endpoint).await;
            assert_eq!(outcome, expected);
            assert_eq!((retries, endpoint.calls().len()), (0, 1));
        }
    }

    #[tokio::test(start_paused = true)]
    async fn each_attempt_gets_what_is_left_of_the_deadline_up_to_the_attempt_timeout() {
        let endpoint = Scripted::new(vec![Err(status(429, Some(2)))]);
        let (outcome, _) = run(&cfg(3), Duration::from_secs(5), &endpoint).await;
        assert_eq!(outcome, Outcome::Content("fine".into()));
        let timeouts: Vec<Duration> = endpoint.calls().into_iter().map(|c| c.1).collect();
        assert_eq!(timeouts, [Duration::from_secs(5), Duration::from_secs(3)]);

        let capped = LlmConfig {
            attempt_timeout_ms: 1_000,
            ..cfg(3)
        };
        let endpoint = Scripted::new(Vec::new());
        run(&capped, Duration::from_secs(5), &endpoint).await;
        assert_eq!(endpoint.calls()[0].1, Duration::from_secs(1));

        let endpoint = Scripted::new(Vec::new());
        let (outcome, _) = run(&cfg(3), Duration::ZERO, &endpoint).await;
        assert_eq!(outcome, Outcome::Failed(LlmError::Deadline, false));
        assert!(endpoint.calls().is_empty(), "no attempt after the deadline");
    }

    #[tokio::test(start_paused = true)]
    async fn shutdown_cuts_the_backoff_short() {
        let endpoint = Scripted::new(vec![Err(status(429, Some(10)))]);
        let shutdown = CancellationToken::new();
        let cfg = cfg(3);
        let started = Instant::now();
        let request = with_retries(
            &cfg,
            started + Duration::from_secs(60),
            &shutdown,
            |timeout| {
                let r = endpoint.attempt(timeout);
                async move { r }
            },
            || {},
        );
        let stop = async {
            // The request is asleep in its backoff once its first attempt is recorded;
            // this loop keeps the runtime busy, so the paused clock does not move.
            for _ in 0..1_000 {
                if !endpoint.calls().is_empty() {
                    break;
                }
                tokio::task::yield_now().await;
            }
            assert_eq!(endpoint.calls().len(), 1, "the first attempt ran");
            shutdown.cancel();
        };
        let (outcome, ()) = tokio::join!(request, stop);
        assert_eq!(outcome, Outcome::Failed(LlmError::ShuttingDown, false));
        assert_eq!(endpoint.calls().len(), 1, "no attempt after the shutdown");
        assert_eq!(
            Instant::now(),
            started,
            "the 10 s backoff was not waited out"
        );
    }
}
