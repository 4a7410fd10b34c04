"""Analysis: equilibria, linearization, controllability and observability."""
