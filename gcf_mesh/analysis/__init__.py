"""Reading results back: metrics over recorded runs, and the one module that draws plots."""
