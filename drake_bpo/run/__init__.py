"""One run: its configuration, the run path of solve, bench and tune, alternatives and robustness."""
