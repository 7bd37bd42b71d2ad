"""Run a command on its own ROS_DOMAIN_ID with loopback-only DDS: `with_domain.py -- CMD...`.

The domain stays claimed until the command exits; SIGINT/SIGTERM are forwarded so the
command can shut down cleanly.
"""
from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_domain import claim_domain, loopback_env


def main(argv: list[str]) -> int:
    if argv and argv[0] == "--":
        argv = argv[1:]
    if not argv:
        print("with_domain.py: error: no command given (usage: with_domain.py -- CMD ...)", file=sys.stderr)
        return 2
    domain, lock = claim_domain()
    env = loopback_env(domain)
    print(f"[with_domain] ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST", file=sys.stderr)
    proc = subprocess.Popen(argv, env=env)

    def forward(signum: int, _frame: object) -> None:
        proc.send_signal(signum)

    signal.signal(signal.SIGINT, forward)
    signal.signal(signal.SIGTERM, forward)
    try:
        return proc.wait()
    finally:
        lock.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
