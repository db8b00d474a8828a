"""The run machinery of ``lf-evaluate``: the runner, its cells and out folder, the CLI, progress, Ray, seed groups.

The per-episode science it runs (rollouts, metrics, scores, leaderboards, figures) is [`evaluation`][]'s.
"""
