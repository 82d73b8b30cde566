"""Goal-line vision (placeholder package; see DESIGN.md)."""
