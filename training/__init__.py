"""Training and scoring: the SB3 adapter, residual policies, evaluation and the ``nfair`` CLI."""
