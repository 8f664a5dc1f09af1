"""The two engines: the monolithic reference and the co-simulation over the generic master."""
