"""Claim a ROS_DOMAIN_ID no other run on this machine holds, and the loopback-only DDS env.

Each test run and each demo gets its own domain so parallel runs never see each other.
A domain is held by an exclusive flock on /tmp/subgoal-ros-domain-<id>.lock for as long as
the returned file object stays open; the kernel drops it when the process dies.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import IO

ROOT = Path(__file__).resolve().parent.parent
FASTDDS_PROFILE = ROOT / "config" / "fastdds_localhost.xml"
# Domain ids 1..101 are the portable range that does not collide with ephemeral ports.
DOMAIN_RANGE = range(1, 102)
LOCK_DIR = Path(os.environ.get("SUBGOAL_DOMAIN_LOCK_DIR", "/tmp"))


class NoFreeDomainError(RuntimeError):
    """Every domain id in the range is held by another run."""


def claim_domain(start: int | None = None) -> tuple[int, IO[str]]:
    """Return (domain id, lock file). Keep the file open while the domain is in use."""
    ids = list(DOMAIN_RANGE)
    offset = (start if start is not None else os.getpid()) % len(ids)
    for k in range(len(ids)):
        domain = ids[(offset + k) % len(ids)]
        path = LOCK_DIR / f"subgoal-ros-domain-{domain}.lock"
        handle = open(path, "a+", encoding="utf-8")  # noqa: SIM115 - held open: the lock lives with it
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise NoFreeDomainError(f"no free ROS_DOMAIN_ID in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}")


def loopback_env(domain: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a ROS process that talks on `domain` over loopback only."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    return env
