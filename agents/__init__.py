"""Reinforcement-learning agents (stable-baselines3) behind the Controller Protocol."""
