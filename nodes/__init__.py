"""Process entry points: one thin module per node."""
