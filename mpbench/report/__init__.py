"""Tables (and later plots and the paper check) rendered from run records, never recomputed."""
