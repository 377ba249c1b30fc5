"""Run the scripted IK controller (`envs.scripted`) on a task and print its success rate.

    python examples/scripted_controller.py --env Pick --backend pybullet --episodes 100
"""

from __future__ import annotations

import argparse
import sys

import physics_bridge as pb
from envs.registration import TASKS
from envs.scripted import run


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Reach", choices=sorted(TASKS))
    parser.add_argument("--backend", default="mujoco", choices=pb.available_backends())
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    rate = run(args.env, args.backend, args.episodes, args.seed, args.robot)
    print(f"{args.env} {args.backend} {args.robot}: success {rate:.1%} over {args.episodes} "
          f"episodes (seeds {args.seed}..{args.seed + args.episodes - 1})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
