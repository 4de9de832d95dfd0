"""What this process may allocate: the memory budget that up-front checks measure work against.

The budget is ``$JAXHEAT_MEMORY_BYTES`` when set, else half of the tightest of
:func:`memory_limits` (the machine's available memory, the address-space limit, the cgroup's).
"""

from __future__ import annotations

import os

MEMORY_ENV = "JAXHEAT_MEMORY_BYTES"  # overrides the budget (bytes), e.g. for a shared machine


def _read_int(path: str) -> int | None:
    try:
        with open(path) as fh:
            text = fh.read().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def memory_limits() -> list[tuple[str, int]]:
    """What this process may still allocate, by each limit that applies: the machine's
    available memory, the address-space limit (``ulimit -v``, RLIMIT_AS) less the process's
    size now, and its cgroup's ``memory.max`` (v2; ``memory.limit_in_bytes`` in v1) less
    its usage."""
    limits = []
    try:
        with open("/proc/meminfo") as fh:
            info = {line.split(":")[0]: line.split()[1] for line in fh}
        limits.append(("the memory available", int(info["MemAvailable"]) * 1024))
    except (OSError, KeyError, IndexError, ValueError):
        try:
            limits.append(("the machine's memory", os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")))
        except (AttributeError, ValueError, OSError):
            limits.append(("an assumed 8 GB", 8 * 2**30))
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        soft = None if soft == resource.RLIM_INFINITY else soft
    except (ImportError, OSError, ValueError):  # not on this platform
        soft = None
    if soft is not None and soft > 0:
        size = 0
        try:
            with open("/proc/self/status") as fh:
                size = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
        except (OSError, StopIteration, ValueError):
            pass
        limits.append(("the address-space limit (ulimit -v) less this process's size", max(soft - size, 0)))
    for limit_path, usage_path in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        limit = _read_int(limit_path)
        if limit is not None and limit < 2**60:
            limits.append(("the cgroup's memory limit less its usage", max(limit - (_read_int(usage_path) or 0), 0)))
            break
    return limits


def memory_budget_bytes() -> int:
    """Bytes an evaluation may use: ``$JAXHEAT_MEMORY_BYTES``, else half of the tightest of
    :func:`memory_limits`."""
    return memory_budget()[0]


def memory_budget() -> tuple[int, str]:
    """``(bytes, where that comes from)``: see :func:`memory_budget_bytes`."""
    if os.environ.get(MEMORY_ENV):
        try:
            return int(float(os.environ[MEMORY_ENV])), f"${MEMORY_ENV}"
        except ValueError:
            raise ValueError(f"${MEMORY_ENV} must be a number of bytes, got {os.environ[MEMORY_ENV]!r}") from None
    name, free = min(memory_limits(), key=lambda item: item[1])
    return free // 2, f"half of {name}, or ${MEMORY_ENV}"


MAX_TASK_STEPS = 1e12  # no run asks for more task-steps (tasks x steps) than this


def check_work(what: str, count: int, steps: int, bytes_per_step: float) -> None:
    """Refuse, before building it, work of ``count`` tasks (or homes) of ``steps`` steps that
    asks for more than MAX_TASK_STEPS task-steps, or whose arrays (``bytes_per_step`` a task
    and step) need more than the budget; ``what`` names the flag or spec in the message."""
    task_steps = float(count) * float(steps)
    if task_steps > MAX_TASK_STEPS:
        raise ValueError(
            f"{what}: {count:,} x {steps:,} steps is {task_steps:.3g} task-steps, more than {MAX_TASK_STEPS:.0e}: "
            f"ask for fewer"
        )
    need = task_steps * bytes_per_step
    budget, source = memory_budget()
    if need > budget:
        raise ValueError(
            f"{what}: {count:,} x {steps:,} steps need about {need / 1e9:.3g} GB for their arrays alone, more than "
            f"the {budget / 1e9:.3g} GB this process may use ({source}): ask for fewer"
        )
