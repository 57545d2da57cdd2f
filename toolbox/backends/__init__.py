"""MIQP backends (placeholder module while the registry is written)."""
