"""The benchmarks ``station bench NAME`` runs: each module measures one stage's error against
its run time (medians of repeats, against a reference or a peer in the same run) and prints a
table. They are never timing asserts in tests."""
