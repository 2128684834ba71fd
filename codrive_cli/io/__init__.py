"""Small I/O helpers: atomic writes, checks of output paths."""
