"""Small I/O helpers (atomic writes)."""
