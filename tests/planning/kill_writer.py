"""Helper of test_outputs.py (run as a script, not a test): kill write_plan_files at every step.

``python kill_writer.py OUT FIRST_TAG`` writes a complete plan tagged FIRST_TAG into OUT, then
for n = 1, 2, ... forks a child that replaces it with a plan tagged ``new<n>`` and SIGKILLs
itself just before its n-th file-system call (rename, replace, fsync, chmod, mkdir, rmdir,
unlink, scandir, the atomic exchange). After each child the parent records what OUT holds:
``old`` (the previous complete plan), ``new`` (the child's complete plan), or ``mixed``, and
the temporary folders left next to it. It stops at the first child that finishes unkilled and
prints one JSON object. No timing is involved: every kill point is hit deterministically.
"""

import json
import os
import signal
import sys
from pathlib import Path

from smsrs_plan.model import files as F
from smsrs_plan.planning.output.files import PLAN_FILES, write_plan_files

HOOKED = ("rename", "replace", "fsync", "chmod", "mkdir", "rmdir", "unlink", "scandir")


def plan_files(tag: str) -> dict:
    return {
        name: (f"{tag} {name}\n" * 2000).encode()
        if name.endswith(".png")
        else f"{tag} {name}\n" * 2000
        for name in PLAN_FILES
    }


def state(out: Path) -> str | None:
    """The tag of the complete plan in ``out``, or None when it is not one complete plan."""
    if not out.is_dir() or sorted(p.name for p in out.iterdir()) != sorted(PLAN_FILES):
        return None
    tags = set()
    for name in PLAN_FILES:
        text = (out / name).read_bytes().decode()
        tag = text.split(" ", 1)[0]
        if text != f"{tag} {name}\n" * 2000:
            return None
        tags.add(tag)
    return tags.pop() if len(tags) == 1 else None


def arm(n: int) -> None:
    """In the child: SIGKILL just before the n-th hooked call."""
    count = [0]

    def hook(fn):
        def wrapped(*args, **kwargs):
            count[0] += 1
            if count[0] == n:
                os.kill(os.getpid(), signal.SIGKILL)
            return fn(*args, **kwargs)

        return wrapped

    for name in HOOKED:
        setattr(os, name, hook(getattr(os, name)))
    if hasattr(F, "_exchange"):  # (absent before issue 13: lets the script run on older code)
        F._exchange = hook(F._exchange)


def main() -> None:
    out, tag = Path(sys.argv[1]), sys.argv[2]
    write_plan_files(out, plan_files(tag))
    records, current = [], tag
    for n in range(1, 500):
        pid = os.fork()
        if pid == 0:
            arm(n)
            write_plan_files(out, plan_files(f"new{n}"))
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        killed = os.WIFSIGNALED(status)
        found = state(out)
        kind = "old" if found == current else "new" if found == f"new{n}" else "mixed"
        leftovers = sorted(p.name for p in out.parent.iterdir() if p.name.startswith("."))
        records.append({"n": n, "killed": killed, "state": kind, "leftovers": leftovers})
        if found is not None:
            current = found
        if not killed:
            break
    print(json.dumps(records))


if __name__ == "__main__":
    main()
