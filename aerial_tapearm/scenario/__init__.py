"""Scenarios: declarative TOML files of steps and checks, the closed step vocabulary, and the runner."""
