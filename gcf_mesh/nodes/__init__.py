"""Process entry points: router, plant, supervisor and robot nodes (``python -m ...``)."""
