"""Studies across many simulation files: convergence (error against time) and extreme cases."""
