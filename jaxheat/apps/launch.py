"""The ``jaxheat`` command's entry point: it checks that this process can start JAX before
importing it, so a limit too tight for JAX itself is one ``error:`` line, not a traceback
from deep inside an import."""

from __future__ import annotations

import sys

MIN_ADDRESS_SPACE_BYTES = 768 * 2**20  # measured: JAX 0.10 on CPU fails to import below about 0.5 GB


def _address_space_limit() -> int | None:
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        return None if soft == resource.RLIM_INFINITY else soft
    except (ImportError, OSError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["control"]:  # the home service runs on NumPy alone: no JAX is imported for it
        from jaxheat.apps.home.cli import main as control_main

        return control_main(argv[1:])
    limit = _address_space_limit()
    if limit is not None and limit < MIN_ADDRESS_SPACE_BYTES:
        raise SystemExit(
            f"error: the address-space limit (ulimit -v) is {limit / 2**20:.0f} MiB; JAX needs about "
            f"{MIN_ADDRESS_SPACE_BYTES / 2**20:.0f} MiB just to start: raise it (ulimit -v unlimited)"
        )
    try:
        from jaxheat.apps.cli import main as cli_main
    except MemoryError:
        raise SystemExit(
            "error: out of memory while starting JAX: free some memory or raise the process's "
            "limits (ulimit -v, the container's memory limit)"
        ) from None
    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())
