"""Fault injection shared by the tests: a disk that fills up midway, and a snapshot of what a folder holds."""

import contextlib
import resource
import signal


@contextlib.contextmanager
def full_disk(limit: int = 64 * 1024):
    """Make every write past `limit` bytes of a file fail with EFBIG, as a full disk fails a write midway."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    old = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write returns an error instead of killing the process
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, old)


def snapshot(folder) -> dict[str, bytes]:
    """Every file under a folder (hidden temporaries included), by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}
