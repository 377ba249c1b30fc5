"""Subcommands `train`, `validate`, `robustness` and `export` of `physics-bridge`.

Heavy imports (torch, stable-baselines3, onnxruntime) happen inside the handlers, so the
parser builds, and `--help` works, without the training extra installed.
"""

from __future__ import annotations

import json

from physics_bridge import available_backends
from physics_bridge.errors import InvalidArgument
from physics_bridge.outputs import output_files, replacing, write_file
from physics_bridge.parallel import add_executor_arguments, executor_from_args


def _backends(text: str) -> list[str]:
    names = [b.strip() for b in text.split(",") if b.strip()]
    installed = available_backends()
    bad = [b for b in names if b not in installed]
    if not names or bad:
        raise InvalidArgument(f"--backends must be a comma-separated list of the installed "
                              f"engines ({', '.join(installed)}); got {text!r}")
    if len(set(names)) != len(names):
        raise InvalidArgument(f"--backends lists an engine twice: {text!r}")
    return names


def _policy_inputs(policy: str) -> list:
    """The files a POLICY argument reads, so that no output is written over one of them."""
    from .policy import resolve

    src = resolve(policy)
    return [p for p in src.iterdir() if p.is_file()] if src.is_dir() else [src]


def _outputs(args, inputs, *options: str) -> dict:
    """Check every output option before the work starts; two options may not name one file."""
    found = output_files({f"--{o}": getattr(args, o) for o in options}, inputs)
    return {what[2:]: path for what, path in found.items()}


def _json_object(text: str | None, option: str, example: str) -> dict:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidArgument(f"{option} must be a JSON object, e.g. '{example}': {exc}") from None
    if not isinstance(value, dict):
        raise InvalidArgument(f"{option} must be a JSON object, e.g. '{example}'")
    return value


def cmd_train(args) -> int:
    from .train import command_line, config_for, train

    overrides = _json_object(args.ppo, "--ppo", '{"gamma": 0.98, "net_arch": [128, 128]}')
    if args.lr is not None:  # --lr 0 is bad input, not "unset"
        overrides["learning_rate"] = args.lr
    if isinstance(overrides.get("net_arch"), list):
        overrides["net_arch"] = tuple(overrides["net_arch"])
    try:
        cfg = config_for(args.env, **overrides)
    except TypeError as exc:
        raise InvalidArgument(f"--ppo: {exc}; the fields are those of training.train.PPOConfig")
    env_kwargs = {"robot": args.robot} if args.robot else {}
    if args.randomize:
        try:
            env_kwargs["randomize"] = json.loads(args.randomize)
        except json.JSONDecodeError as exc:
            raise InvalidArgument(f"--randomize must be a JSON object of envs.Randomization "
                                  f"fields, e.g. '{{\"latency_steps\": [0, 2]}}': {exc}") from None
    if args.seeds is not None:
        return _train_seeds(args, cfg, env_kwargs)
    result = train(args.env, args.backend, args.steps, seed=args.seed, out=args.out,
                   n_envs=args.n_envs, config=cfg, vec=args.vec, env_kwargs=env_kwargs,
                   progress_bar=not args.no_progress, command=command_line(), force=args.force)
    print(f"trained {result.meta['env']} in {result.meta['backend']}: {result.steps} steps in "
          f"{result.wall_time_s:.0f} s -> {result.out}")
    return 0


def _train_seeds(args, cfg, env_kwargs) -> int:
    from .seeds import parse_seeds, train_seeds
    from .train import command_line

    results = train_seeds(args.env, args.backend, args.steps, parse_seeds(args.seeds), args.out,
                          args.n_envs, cfg, args.vec, env_kwargs, command=command_line(),
                          force=args.force, executor=executor_from_args(args),
                          show_progress=not args.no_progress)
    for r in results:
        print(f"seed {r['seed']}: {r['steps']} steps in {r['wall_time_s']:.0f} s -> {r['out']}")
    return 0


def cmd_imitate(args) -> int:
    from .imitate import ImitationConfig, imitate
    from .train import command_line

    fields = {k: v for k, v in (("episodes", args.episodes), ("rounds", args.rounds),
                                ("noise", args.noise), ("beta", args.beta),
                                ("epochs", args.epochs), ("round_noise", args.round_noise),
                                ("reset_spread", args.reset_spread),
                                ("goal_weight", args.goal_weight),
                                ("goal_radius", args.goal_radius))
              if v is not None}
    if args.anneal:
        fields["anneal"] = True
    if args.net_arch:
        try:
            fields["net_arch"] = tuple(int(v) for v in args.net_arch.split(","))
        except ValueError:
            raise InvalidArgument(f"--net-arch takes comma-separated layer sizes, e.g. 128,128; "
                                  f"got {args.net_arch!r}") from None
    env_kwargs = {"robot": args.robot} if args.robot else {}
    randomize = _json_object(args.randomize, "--randomize", '{"latency_steps": [0, 1]}')
    if args.randomize:
        env_kwargs["randomize"] = randomize
    result = imitate(args.env, args.backend, seed=args.seed, out=args.out,
                     config=ImitationConfig(**fields), env_kwargs=env_kwargs,
                     progress_bar=not args.no_progress, command=command_line(), force=args.force)
    for r in result.meta["rounds"]:
        print(f"round {r['round']}: {r['acting']}: success {100 * r['success']:.0f}%, "
              f"{r['samples']} samples, loss {r['loss']:.4f}")
    print(f"imitated {result.meta['method'].rsplit(' ', 1)[-1]} on {result.meta['env']} in "
          f"{result.meta['backend']}: {result.steps} steps in {result.wall_time_s:.0f} s "
          f"-> {result.out}")
    return 0


def cmd_validate(args) -> int:
    from .robustness import perturbation
    from .validate import format_report, plot, validate

    backends = _backends(args.backends)
    wrappers: dict = {}
    for item in args.perturb or ():
        backend, sep, name = item.partition(":")
        if not sep or backend not in backends:
            raise InvalidArgument(f"--perturb takes BACKEND:NAME with BACKEND in {backends}, "
                                  f"got {item!r}")
        wrappers.setdefault(backend, []).append(perturbation(name))
    outputs = _outputs(args, _policy_inputs(args.policy), "json", "plot", "video")
    if "video" in outputs:  # everything about the video is checked before the episodes
        from physics_bridge.viz import check_video_path
        check_video_path(outputs["video"], "--video")
        if len(backends) < 2:
            raise InvalidArgument("--video shows engines side by side: give two --backends")
        if args.video_episodes < 1:
            raise InvalidArgument(f"--video-episodes must be >= 1, got {args.video_episodes}")
    result = validate(args.policy, args.env, backends, args.episodes, args.seed,
                      env_kwargs={"robot": args.robot} if args.robot else None,
                      wrappers=wrappers, divergence_episodes=args.divergence_episodes,
                      show_progress=not args.no_progress, executor=executor_from_args(args),
                      episodes_per_job=args.episodes_per_job)
    print(format_report(result))
    if "json" in outputs:
        write_file(outputs["json"], json.dumps(result, indent=2) + "\n")
    if "plot" in outputs:
        with replacing(outputs["plot"]) as tmp:
            plot(result, tmp)
    if "video" in outputs:
        _video(args, backends, outputs["video"])
    return 1 if result["transfer_failure"] else 0


def _video(args, backends, path) -> None:
    from physics_bridge.progress import progress

    from .video import record

    with progress(args.video_episodes, "recording video", not args.no_progress) as tick:
        rec = record(args.policy, args.env, backends[:2], args.video_episodes, args.seed,
                     path, env_kwargs={"robot": args.robot} if args.robot else None,
                     progress=tick)
    w, h = rec.size
    print(f"wrote {rec.path} ({len(rec.frames)} frames, {w}x{h}, {len(rec.seeds)} episodes "
          f"in {', '.join(rec.backends)}) in {rec.seconds:.1f} s")


def cmd_robustness(args) -> int:
    from .robustness import format_table, robustness

    backends = _backends(args.backend)
    outputs = _outputs(args, _policy_inputs(args.policy), "json")
    result = robustness(args.policy, args.env, backends, args.episodes, args.seed,
                        show_progress=not args.no_progress, executor=executor_from_args(args),
                        episodes_per_job=args.episodes_per_job,
                        env_kwargs={"robot": args.robot} if args.robot else None)
    print(format_table(result))
    if "json" in outputs:
        write_file(outputs["json"], json.dumps(result, indent=2) + "\n")
    return 0


def cmd_export(args) -> int:
    from .export import PARITY_TOLERANCE, export

    r = export(args.policy, args.onnx, n_check=args.n_check)
    verdict = "ok" if r.parity_ok else f"FAILED (tolerance {PARITY_TOLERANCE:g})"
    print(f"wrote {r.path} ({r.size_bytes / 1024:.1f} KiB); parity vs torch over {r.n_checked} "
          f"observations: max abs diff {r.max_abs_diff:.2e} {verdict}; onnxruntime "
          f"{r.inference_us_per_step:.1f} us per step (batch 1, 1 thread)")
    return 0 if r.parity_ok else 1


def cmd_convert(args) -> int:
    from .convert import convert_policy

    folder = convert_policy(args.src, args.out, args.env, args.robot)
    print(f"wrote the policy bundle {folder} (manifest.json, actor.pt"
          f"{', obs_norm.json' if (folder / 'obs_norm.json').exists() else ''})")
    return 0


def robot_argument(parser) -> None:
    parser.add_argument("--robot", default=None, metavar="ROBOT",
                        help="a bundled robot (panda, iiwa, xarm6) or any model file that both "
                             "engines load; its task spec is derived from the model "
                             "(default: the env's, panda)")


def add_commands(subparsers) -> None:
    """Register train, validate, robustness and export on the main CLI's subparsers."""
    from .train import DEFAULT_N_ENVS, VECS
    from .validate import EPISODES_PER_JOB, HELD_OUT_SEED

    def common(p):
        p.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    def per_job(p):
        p.add_argument("--episodes-per-job", type=int, default=EPISODES_PER_JOB, metavar="N",
                       help=f"seeds per job of --executor (default {EPISODES_PER_JOB}); the "
                       "result does not depend on it")

    p = subparsers.add_parser("train", help="train a PPO policy in one engine",
                              description="PPO (stable-baselines3) on vector envs; saves "
                              "a policy bundle (manifest.json, actor.pt, obs_norm.json), "
                              "checkpoints/ and tb/.")
    p.add_argument("env", metavar="ENV", help="Reach, Pick, ReachAvoid or a full gymnasium id")
    p.add_argument("--backend", required=True, choices=available_backends())
    robot_argument(p)
    p.add_argument("--steps", type=int, required=True, help="environment steps in total, "
                   "rounded up to whole PPO rollouts (the run records both)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seeds", metavar="S,S,...", default=None,
                   help="one run per seed (e.g. 0,1,2), each into OUT/seed_<S>/, as jobs of "
                   "--executor; replaces --seed")
    p.add_argument("--out", default="runs/ppo", help="output directory (default runs/ppo)")
    p.add_argument("--n-envs", type=int, default=DEFAULT_N_ENVS,
                   help=f"envs stepped together (default {DEFAULT_N_ENVS}); each PPO rollout "
                   "is split between them")
    p.add_argument("--vec", choices=VECS, default="batched",
                   help="vector env: batched steps every env in this process (default; "
                   "training.vec), dummy wraps each in SB3's DummyVecEnv, subproc runs them in "
                   "worker processes")
    p.add_argument("--ppo", metavar="JSON", default=None,
                   help='PPO settings over the task\'s (training.train.PPOConfig fields), e.g. '
                   '\'{"gamma": 0.98, "rollout": 2048}\'')
    p.add_argument("--lr", type=float, default=None, help="override the learning rate")
    p.add_argument("--force", action="store_true",
                   help="replace a policy already in --out (it may hold hours of work)")
    p.add_argument("--randomize", metavar="JSON", default=None,
                   help='domain randomisation during training, envs.Randomization fields as '
                   'JSON, e.g. \'{"latency_steps": [0, 2]}\' (unset fields take their defaults)')
    common(p)
    add_executor_arguments(p)
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser(
        "imitate", help="behaviour-clone a controller (DAgger) into a policy",
        description="Round 0 runs the controller (envs.scripted's IK controller; for ReachAvoid "
        "envs.avoiding's, which sees the obstacles' state and the arm's collision shapes) with "
        "action noise; every later round runs the policy trained so far while the controller "
        "labels its states. Writes a policy bundle like train's.")
    p.add_argument("env", metavar="ENV", help="Pick, Reach or ReachAvoid")
    p.add_argument("--backend", required=True, choices=available_backends())
    robot_argument(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/bc", help="output directory (default runs/bc)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per round (default 200)")
    p.add_argument("--rounds", type=int, default=None, help="DAgger rounds after round 0 "
                   "(default 4)")
    p.add_argument("--noise", type=float, default=None,
                   help="std of the noise on the controller's actions in round 0 (default 0.3)")
    p.add_argument("--beta", type=float, default=None, help="probability that the controller "
                   "acts in the later rounds (default 0.2)")
    p.add_argument("--epochs", type=int, default=None, help="epochs per round (default 30)")
    p.add_argument("--round-noise", type=float, default=None, help="std of the noise on the "
                   "acting actions (policy's or controller's) in the later rounds (default 0)")
    p.add_argument("--reset-spread", type=float, default=None, metavar="RAD",
                   help="start every collection episode with the arm joints at home + "
                        "U(-RAD, RAD) (default 0: at home)")
    p.add_argument("--goal-weight", type=float, default=None, metavar="W",
                   help="weight in the least squares of the states within --goal-radius of the "
                        "goal (default 1: every state alike)")
    p.add_argument("--goal-radius", type=float, default=None, metavar="M",
                   help="distance to the goal [m] under which --goal-weight applies "
                        "(default 0.04)")
    p.add_argument("--anneal", action="store_true", help="let the learning rate fall to 0 "
                   "along a cosine over each round's epochs (default: constant)")
    p.add_argument("--net-arch", default=None, metavar="N,N", help="hidden layers (default 128,128)")
    p.add_argument("--randomize", metavar="JSON", default=None,
                   help="domain randomisation while collecting, as for train")
    p.add_argument("--force", action="store_true", help="replace a policy already in --out")
    common(p)
    p.set_defaults(func=cmd_imitate)

    p = subparsers.add_parser("validate", help="run a policy with the same seeds in each engine",
                              description="Success (95% Wilson CI), return and length per "
                              "engine, paired bootstrap gap, open-loop divergence. Exit 1 on a "
                              "transfer failure.")
    p.add_argument("policy", metavar="POLICY", help="policy directory, SB3 .zip or .onnx")
    p.add_argument("--env", required=True)
    robot_argument(p)
    p.add_argument("--backends", default=",".join(available_backends()),
                   help="comma-separated; the first is the open-loop reference")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED,
                   help=f"first episode seed (default {HELD_OUT_SEED}, disjoint from training)")
    p.add_argument("--json", metavar="OUT.json")
    p.add_argument("--plot", metavar="OUT.png")
    p.add_argument("--perturb", action="append", metavar="BACKEND:NAME",
                   help="deliberate mismatch in one engine (damping_x10, damping_x3, "
                   "obs_noise_5mm, init_spread); repeatable")
    p.add_argument("--divergence-episodes", type=int, default=None,
                   help="episodes replayed open loop (default: all)")
    p.add_argument("--video", metavar="OUT.mp4|OUT.gif",
                   help="the first two engines side by side on the first seeds, without "
                   "--perturb (MP4 needs the video extra)")
    p.add_argument("--video-episodes", type=int, default=3, help="episodes in the video "
                   "(default 3)")
    common(p)
    per_job(p)
    add_executor_arguments(p)
    p.set_defaults(func=cmd_validate)

    p = subparsers.add_parser("robustness", help="success under parameter, sensing and "
                              "latency perturbations")
    p.add_argument("policy", metavar="POLICY")
    p.add_argument("--env", required=True)
    robot_argument(p)
    p.add_argument("--backend", default=",".join(available_backends()),
                   help="engine, or a comma-separated list (default both)")
    p.add_argument("--episodes", type=int, default=50, help="episodes per test and engine")
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED)
    p.add_argument("--json", metavar="OUT.json")
    common(p)
    per_job(p)
    add_executor_arguments(p)
    p.set_defaults(func=cmd_robustness)

    p = subparsers.add_parser("export", help="export a policy to ONNX and check parity")
    p.add_argument("policy", metavar="POLICY")
    p.add_argument("--onnx", metavar="OUT.onnx",
                   help="output file (default: policy.onnx inside the bundle, recorded in its "
                   "manifest)")
    p.add_argument("--n-check", type=int, default=1000, help="observations for the parity check")
    p.set_defaults(func=cmd_export)

    p = subparsers.add_parser(
        "convert-policy", help="turn a trusted SB3 run (policy.zip + vecnormalize.pkl) into a "
        "bundle", description="Reads policy.zip and vecnormalize.pkl, which UNPICKLE code: run "
        "it only on folders you trust. The bundle it writes loads without running code.")
    p.add_argument("src", metavar="SB3_DIR", help="folder holding policy.zip (and vecnormalize.pkl)")
    p.add_argument("--out", metavar="DIR", help="bundle folder (default: SB3_DIR itself)")
    p.add_argument("--env", default=None, help="the task it was trained on (Reach, Pick, "
                   "ReachAvoid; default: the run's train.json)")
    robot_argument(p)
    p.set_defaults(func=cmd_convert)
