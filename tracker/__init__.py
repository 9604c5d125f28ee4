"""tracker: full-body pose from depth (thesis ch. 6, chapters 3–5). Not started yet."""
