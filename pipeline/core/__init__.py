"""The shared core: vocabulary, units, errors, model types, the session, safe file output,
timing and small helpers. Every stage and ``nav/`` may import it; it imports no stage."""
