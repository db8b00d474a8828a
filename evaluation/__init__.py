"""Running policies on scenarios and scoring them: rollouts, metrics, suites, leaderboards, figures."""
