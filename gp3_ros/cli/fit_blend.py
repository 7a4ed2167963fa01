"""``gp3 fit-blend``: fit each ETH/UCY split model's blend with constant velocity (``cv_blend``)
on nested leave-one-scene-out folds of its training scenes, and write the blended models.

``--nested-models DIR`` holds the folds' sub-models ``<split>-<scene>.pt`` (each trained with
``gp3 train-predictor`` on a fold root made under ``--nested-roots``; docs/predictor.md),
``--models-dir`` the split models to blend (default the shipped ones); ``--out DIR`` gets
``<split>.pt`` each, which ``gp3 eval-predictor --benchmark eth-ucy --models-dir DIR``
evaluates. The method: :mod:`gp3_ros.prediction.graph.blend_fit`.
"""

from __future__ import annotations

from pathlib import Path

from gp3_ros.cli.common import add_json_flag, emit_json, log, positive_int
from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_json_atomic
from gp3_ros.core.paths import models_dir


def register(sub) -> None:
    p = sub.add_parser("fit-blend", help="fit the ETH/UCY models' blend with constant velocity",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--eth-ucy", type=Path, required=True,
                   help="ETH/UCY root (<split>/{train,val,test}/*.txt)")
    p.add_argument("--nested-models", type=Path, required=True,
                   help="directory of the folds' sub-models <split>-<scene>.pt")
    p.add_argument("--models-dir", type=Path, default=None,
                   help="directory of the split models <split>.pt to blend (default the "
                        "shipped models/predictor/eth_ucy)")
    p.add_argument("--nested-roots", type=Path, default=None,
                   help="where the folds' symlinked ETH/UCY roots are made (default "
                        "NESTED_MODELS/roots)")
    p.add_argument("--out", type=Path, required=True,
                   help="directory the blended models <split>.pt are written to")
    p.add_argument("--report", type=Path, default=None,
                   help="also write the JSON report (every blend's parameters, fold and test "
                        "figures) to this file")
    p.add_argument("--steps", type=positive_int, default=400,
                   help="Adam steps of each fit (default 400)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import torch  # heavy: only when the command runs

    from gp3_ros.prediction.graph.blend_fit import fit_blends

    for flag, d in (("--eth-ucy", args.eth_ucy), ("--nested-models", args.nested_models)):
        if not d.is_dir():
            raise InputError(f"{flag} = {str(d)!r} is not a directory")
    mdir = args.models_dir or models_dir() / "predictor" / "eth_ucy"
    if not mdir.is_dir():
        raise InputError(f"--models-dir = {str(mdir)!r} is not a directory")
    torch.set_num_threads(1)
    command = (f"gp3 fit-blend --eth-ucy {args.eth_ucy} --nested-models {args.nested_models} "
               f"--models-dir {mdir} --out {args.out}"
               + (f" --nested-roots {args.nested_roots}" if args.nested_roots else "")
               + (f" --steps {args.steps}" if args.steps != 400 else ""))
    report = fit_blends(args.eth_ucy, args.nested_models, mdir, args.out, args.nested_roots,
                        steps=args.steps, command=command, log=log)
    m = report["test_mean"]
    log(f"test mean ADE / FDE: constant velocity {m['constant_velocity']['ade']:.4f} / "
        f"{m['constant_velocity']['fde']:.4f}, model {m['model']['ade']:.4f} / "
        f"{m['model']['fde']:.4f}, written blends {m['written']['ade']:.4f} / "
        f"{m['written']['fde']:.4f}")
    if args.report:
        write_json_atomic(args.report, report, sort_keys=False)
    if args.json:
        emit_json(report)
    return 0
