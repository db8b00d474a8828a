"""Reinforcement-learning agents (stable-baselines3) behind the Controller Protocol.

The registry offers the shipped models of ``agents/pretrained/`` (``ppo``, ``sac``,
``neurorobust+sac``, …) and ``ALGO:PATH`` specs through [`policies.catalog`][], whatever is
imported first; loading checks every file's sha256 first (see [`agents.loading`][]).
Importing this package imports neither torch nor stable-baselines3.
"""
