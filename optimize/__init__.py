"""Optimizers and error models: Theorem 2's E(P), the regular-case Algorithms 1 and 2."""
