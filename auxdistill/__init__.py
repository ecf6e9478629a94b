"""AuxDistill: the learner and tooling (trainer, evaluation, logging, tables, benchmarks)."""
