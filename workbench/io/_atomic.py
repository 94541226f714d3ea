"""The atomic writer lives in the core (`workbench.atomic`, used by the range log too); exporters
import it from here as before."""

from workbench.atomic import atomic_path, write_bytes_atomic, write_text_atomic

__all__ = ["atomic_path", "write_bytes_atomic", "write_text_atomic"]
