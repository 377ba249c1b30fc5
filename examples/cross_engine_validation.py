"""Train in one engine, check in the other: the library API behind the `physics-bridge train`,
`validate`, `robustness` and `export` commands.

Run from the repository root (needs the rl extra: pip install "physics-bridge[rl]"):

    PYTHONPATH=. python examples/cross_engine_validation.py                   # bundled policy
    PYTHONPATH=. python examples/cross_engine_validation.py --train 150000    # train first
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from training.export import export
from training.policy import load_policy
from training.robustness import format_table, perturbation, robustness
from training.train import train
from training.validate import format_report, plot, validate

BUNDLED = "reach_pybullet"  # a policy bundled with the package


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=int, default=0, metavar="STEPS",
                        help="train a fresh PyBullet policy for STEPS steps instead of loading "
                        "the bundled one")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--out", default=None, help="output folder (default: a new folder "
                        "under the system's temporary directory)")
    args = parser.parse_args(argv)
    # made only when no --out is given: a default evaluated at parse time would leave an empty
    # folder behind on every run
    out = Path(args.out if args.out else tempfile.mkdtemp(prefix="pb_cross_engine_"))
    out.mkdir(parents=True, exist_ok=True)

    # 1. A policy trained in PyBullet: train one, or take the bundled one.
    if args.train:
        run = train("Reach", "pybullet", args.train, seed=0, out=out / "reach_pybullet")
        source = run.out
        print(f"trained in {run.wall_time_s:.0f} s")
    else:
        source = BUNDLED
    policy = load_policy(source)  # the actor and its observation statistics behind act(obs)

    # 2. The same seeds in both engines: success with CIs, gap, open-loop divergence.
    result = validate(policy, "Reach", backends=("pybullet", "mujoco"), episodes=args.episodes)
    print(format_report(result))
    (out / "validate.json").write_text(json.dumps(result, indent=2))
    plot(result, out / "validate.png")

    # 3. A deliberate mismatch: 10x joint damping in MuJoCo only must read as a transfer failure.
    broken = validate(policy, "Reach", episodes=args.episodes, divergence_episodes=5,
                      wrappers={"mujoco": [perturbation("damping_x10")]})
    print("with 10x damping in mujoco:", "transfer failure" if broken["transfer_failure"]
          else "no transfer failure")

    # 4. What breaks it: parameter noise, sensing noise, initial-state spread, latency.
    print(format_table(robustness(policy, "Reach", episodes=max(args.episodes // 3, 5))))

    # 5. ONNX for deployment: parity against torch and the per-step inference cost.
    r = export(source, out / "reach.onnx")
    print(f"ONNX: max abs diff {r.max_abs_diff:.1e} over {r.n_checked} observations, "
          f"{r.inference_us_per_step:.1f} us per step")
    onnx_result = validate(r.path, "Reach", backends=("mujoco",), episodes=args.episodes)
    print(f"ONNX policy in mujoco: {100 * onnx_result['success_rate']['mujoco']:.0f}% success")
    print(f"files in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
