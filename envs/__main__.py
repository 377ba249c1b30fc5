"""`python -m envs`: the observation layout of every task, as the README's markdown tables."""

from __future__ import annotations

from .observation import ObsLayout, robot_fields
from .registration import TASKS, env_class


def layout_tables(n_arm: int = 7) -> str:
    """One table per task, for an arm with n_arm arm joints (the Panda has 7)."""
    out = []
    for task in TASKS:
        cls = env_class(task).task_class
        layout = ObsLayout(robot_fields(n_arm, cls.uses_gripper) + tuple(cls.obs_fields))
        out.append(f"{task} ({layout.size} values for a {n_arm}-joint arm):\n\n"
                   f"{layout.markdown()}\n")
    return "\n".join(out)


if __name__ == "__main__":
    print(layout_tables())
