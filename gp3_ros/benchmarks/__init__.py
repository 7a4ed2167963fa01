"""Speed and quality benchmarks (``gp3 bench <name>``). They measure and report; they never assert."""
