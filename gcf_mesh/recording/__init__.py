"""Recording runs to MCAP files that Foxglove opens, and reading them back."""
