"""The studies: sweeps, convergence, the cross-check, the paper's experiments and the further-work studies."""
