"""Re-export of the one atomic writer, `workbench.atomic` (kept for the old import path)."""

from workbench.atomic import atomic_path, symlink_atomic, write_bytes_atomic, write_text_atomic

__all__ = ["atomic_path", "symlink_atomic", "write_bytes_atomic", "write_text_atomic"]
