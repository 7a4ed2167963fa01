"""Every shipped model (models/**/*.pt) carries a provenance file that matches it.

``models/<...>/<stem>.provenance.yaml`` says what made the file (command), on what data, how far
it trained (steps) and what it measures (metrics), and pins it by sha256: a retrained model
committed without its provenance, or with a stale one, fails here.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pytest
import torch
import yaml

MODELS = Path(__file__).resolve().parents[1] / "models"
REPO = MODELS.parent
REQUIRED = ("file", "sha256", "kind", "summary", "command", "data", "steps", "metrics")


def _provenance_of(model: Path) -> Path:
    return model.with_name(model.stem + ".provenance.yaml")


def _models() -> list[Path]:
    return sorted(MODELS.rglob("*.pt"))


def test_every_model_has_a_provenance_file_and_every_provenance_file_a_model():
    models = _models()
    assert models, "no shipped models found under models/"
    missing = [str(m.relative_to(REPO)) for m in models if not _provenance_of(m).is_file()]
    assert not missing, f"models without a provenance file: {missing}"
    orphans = [str(p.relative_to(REPO)) for p in MODELS.rglob("*.provenance.yaml")
               if not p.with_name(p.name.removesuffix(".provenance.yaml") + ".pt").is_file()]
    assert not orphans, f"provenance files without their model: {orphans}"


@pytest.mark.parametrize("model", _models(), ids=lambda p: str(p.relative_to(MODELS)))
def test_provenance_matches_its_model(model: Path):
    prov = yaml.safe_load(_provenance_of(model).read_text())
    missing = [k for k in REQUIRED if not prov.get(k)]
    assert not missing, f"{model.name}: provenance lacks {missing}"
    base = MODELS / model.relative_to(MODELS).parts[0]  # models/policy or models/predictor
    assert prov["file"] == str(model.relative_to(base))
    digest = hashlib.sha256(model.read_bytes()).hexdigest()
    assert prov["sha256"] == digest, f"{model.name}: sha256 {digest} is not the provenance's {prov['sha256']}"

    ckpt = torch.load(model, weights_only=True, map_location="cpu")
    assert prov["kind"] == ckpt["kind"]
    meta, steps = ckpt["meta"], prov["steps"]
    if ckpt["kind"] == "gp3_ros.policy":
        ts = meta["train_state"]
        assert steps["prediction"] == ckpt["prediction"]
        for key in ("warm_passes_done", "dagger_rounds_done", "ppo_updates_done", "env_steps", "labels"):
            assert steps[key] == ts[key], f"{model.name}: steps.{key}"
    else:
        assert prov["class"] == ckpt["class"]
        assert steps["selected_step"] == meta["step"] and steps["seed"] == meta["seed"]
        for key, value in meta["val"].items():
            assert prov["metrics"]["val"][key] == pytest.approx(value, abs=5e-5), f"{model.name}: val {key}"
        assert prov["data"]["n_train_windows"] == meta["n_train_windows"]
        assert ("cv_blend" in ckpt) == ("blend_fold_score" in prov["metrics"])
        # the horizon: as the provenance says, and as a models/predictor/<name>_<N>/ folder says
        horizon = ckpt["config"]["horizon"]
        if "horizon" in prov:
            assert prov["horizon"] == horizon, f"{model.name}: horizon"
        folder = re.fullmatch(r"[a-z_]+?_(\d+)", model.parent.name)
        if folder:
            assert horizon == int(folder.group(1)), f"{model}: horizon {horizon} in {model.parent.name}/"

    # Files the provenance points at (curves, reports) are in the tree.
    text = yaml.safe_dump(prov)
    for ref in set(re.findall(r"reports/[\w./-]+\.(?:jsonl|json)", text)):
        assert (REPO / ref).is_file(), f"{model.name}: provenance cites {ref}, which is not in the tree"
