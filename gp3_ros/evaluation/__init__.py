"""Benchmark suites (leaderboard, nocrash, conditions), the eight driving conditions, a resumable
parallel runner and the results report. Entry points: ``gp3 evaluate`` and ``gp3 report``;
definitions and measured tables in docs/evaluation.md."""
