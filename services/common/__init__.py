"""Small utilities shared by services and the CLI (YAML with line-aware errors, atomic writes)."""
